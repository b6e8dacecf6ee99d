//! Splits a byte stream fed in chunks of any size into lines (LF or CR LF), without
//! copying except for a line that straddles two chunks.

use memchr::memchr_iter;

/// One line handed to the callback.
pub struct Line<'a> {
    /// The line without its LF (a trailing CR is kept: callers strip it).
    pub bytes: &'a [u8],
    /// Stream offset of the line's first byte.
    pub offset: u64,
    /// False only for a last line that had no line ending.
    pub terminated: bool,
}

/// The splitter's state between chunks.
#[derive(Default)]
pub struct LineSplitter {
    carry: Vec<u8>,
    carry_offset: u64,
    offset: u64,
}

impl LineSplitter {
    /// Feeds a chunk; calls `f` for every line it completes.
    pub fn feed(&mut self, chunk: &[u8], mut f: impl FnMut(Line<'_>)) {
        let base = self.offset;
        self.offset += chunk.len() as u64;
        let mut start = 0usize;
        if !self.carry.is_empty() {
            match memchr::memchr(b'\n', chunk) {
                None => {
                    self.carry.extend_from_slice(chunk);
                    return;
                }
                Some(nl) => {
                    self.carry.extend_from_slice(&chunk[..nl]);
                    f(Line {
                        bytes: &self.carry,
                        offset: self.carry_offset,
                        terminated: true,
                    });
                    self.carry.clear();
                    start = nl + 1;
                }
            }
        }
        let rest = &chunk[start..];
        let mut ls = 0usize;
        for nl in memchr_iter(b'\n', rest) {
            f(Line {
                bytes: &rest[ls..nl],
                offset: base + (start + ls) as u64,
                terminated: true,
            });
            ls = nl + 1;
        }
        if ls < rest.len() {
            self.carry.extend_from_slice(&rest[ls..]);
            self.carry_offset = base + (start + ls) as u64;
        }
    }

    /// Ends the stream: hands over a last line without line ending, if any.
    pub fn finish(&mut self, mut f: impl FnMut(Line<'_>)) {
        if !self.carry.is_empty() {
            let line = std::mem::take(&mut self.carry);
            f(Line {
                bytes: &line,
                offset: self.carry_offset,
                terminated: false,
            });
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn split(data: &[u8], chunk: usize) -> Vec<(Vec<u8>, u64, bool)> {
        let mut s = LineSplitter::default();
        let mut out = Vec::new();
        for c in data.chunks(chunk) {
            s.feed(c, |l| out.push((l.bytes.to_vec(), l.offset, l.terminated)));
        }
        s.finish(|l| out.push((l.bytes.to_vec(), l.offset, l.terminated)));
        out
    }

    #[test]
    fn any_chunking_gives_the_same_lines() {
        let data = b"ab\r\ncde\n\nfgh";
        let expected = vec![
            (b"ab\r".to_vec(), 0, true),
            (b"cde".to_vec(), 4, true),
            (b"".to_vec(), 8, true),
            (b"fgh".to_vec(), 9, false),
        ];
        for chunk in 1..=data.len() {
            assert_eq!(split(data, chunk), expected, "chunk {chunk}");
        }
        assert!(split(b"x\n", 1).iter().all(|l| l.2));
    }
}

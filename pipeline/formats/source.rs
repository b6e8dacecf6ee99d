//! Opening a raw input: transparent gzip / zstd decompression (detected by magic bytes,
//! not by the file name), and the blake3 hash and size of the bytes on disk, computed
//! while the file streams through, so a file is read once.

use std::fs::File;
use std::io::{self, BufReader, Read, Seek};
use std::path::Path;

/// Compression of a source file.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Compression {
    None,
    Gzip,
    Zstd,
}

impl Compression {
    pub fn name(self) -> &'static str {
        match self {
            Compression::None => "none",
            Compression::Gzip => "gzip",
            Compression::Zstd => "zstd",
        }
    }
}

/// Reads a file, hashing every byte read from disk.
pub struct HashingReader<R> {
    inner: R,
    hasher: blake3::Hasher,
    bytes: u64,
}

impl<R: Read> Read for HashingReader<R> {
    fn read(&mut self, buf: &mut [u8]) -> io::Result<usize> {
        let n = self.inner.read(buf)?;
        self.hasher.update(&buf[..n]);
        self.bytes += n as u64;
        Ok(n)
    }
}

enum Decoder {
    Plain(Box<HashingReader<File>>),
    Gzip(Box<flate2::read::MultiGzDecoder<HashingReader<File>>>),
    Zstd(Box<zstd::stream::read::Decoder<'static, BufReader<HashingReader<File>>>>),
}

/// A source being read: decompressed bytes out, hash and size of the file at the end.
pub struct Source {
    decoder: Decoder,
    pub compression: Compression,
}

/// Identity of a source file once read.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct SourceDigest {
    /// Size of the file on disk.
    pub bytes: u64,
    /// blake3 of the file on disk, hex.
    pub blake3: String,
    pub compression: Compression,
}

impl Source {
    /// Opens `path`, sniffing its compression from its first bytes.
    pub fn open(path: &Path) -> io::Result<Source> {
        let mut file = File::open(path)?;
        let mut magic = [0u8; 4];
        let mut got = 0;
        while got < 4 {
            let n = file.read(&mut magic[got..])?;
            if n == 0 {
                break;
            }
            got += n;
        }
        file.rewind()?;
        let hashing = HashingReader {
            inner: file,
            hasher: blake3::Hasher::new(),
            bytes: 0,
        };
        let (decoder, compression) = if got >= 2 && magic[..2] == [0x1f, 0x8b] {
            (
                Decoder::Gzip(Box::new(flate2::read::MultiGzDecoder::new(hashing))),
                Compression::Gzip,
            )
        } else if got == 4 && magic == [0x28, 0xb5, 0x2f, 0xfd] {
            (
                Decoder::Zstd(Box::new(zstd::stream::read::Decoder::new(hashing)?)),
                Compression::Zstd,
            )
        } else {
            (Decoder::Plain(Box::new(hashing)), Compression::None)
        };
        Ok(Source { decoder, compression })
    }

    /// Bytes read from disk so far (compressed bytes for a compressed file).
    pub fn position(&self) -> u64 {
        match &self.decoder {
            Decoder::Plain(h) => h.bytes,
            Decoder::Gzip(d) => d.get_ref().bytes,
            Decoder::Zstd(d) => d.get_ref().get_ref().bytes,
        }
    }

    /// Finishes reading: hashes whatever the decompressor left unread, returns the digest.
    pub fn finish(self) -> io::Result<SourceDigest> {
        let mut hashing = match self.decoder {
            Decoder::Plain(h) => *h,
            Decoder::Gzip(d) => d.into_inner(),
            Decoder::Zstd(d) => d.finish().into_inner(),
        };
        io::copy(&mut hashing, &mut io::sink())?;
        Ok(SourceDigest {
            bytes: hashing.bytes,
            blake3: hashing.hasher.finalize().to_hex().to_string(),
            compression: self.compression,
        })
    }
}

impl Read for Source {
    fn read(&mut self, buf: &mut [u8]) -> io::Result<usize> {
        match &mut self.decoder {
            Decoder::Plain(r) => r.read(buf),
            Decoder::Gzip(r) => r.read(buf),
            Decoder::Zstd(r) => r.read(buf),
        }
    }
}

/// Reads `source` to the end in chunks of `chunk` bytes, handing each to `f` with the
/// number of bytes read from disk so far; read errors become `E` through `on_io`.
pub fn for_each_chunk<E>(
    source: &mut Source,
    chunk: usize,
    on_io: impl Fn(io::Error) -> E,
    mut f: impl FnMut(&[u8], u64) -> Result<(), E>,
) -> Result<(), E> {
    let mut buf = vec![0u8; chunk];
    loop {
        let mut filled = 0;
        while filled < buf.len() {
            match source.read(&mut buf[filled..]) {
                Ok(0) => break,
                Ok(n) => filled += n,
                Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
                Err(e) => return Err(on_io(e)),
            }
        }
        if filled == 0 {
            return Ok(());
        }
        f(&buf[..filled], source.position())?;
        if filled < buf.len() {
            return Ok(());
        }
    }
}

/// blake3 of a whole file, hex.
pub fn hash_file(path: &Path) -> io::Result<(u64, String)> {
    let mut h = blake3::Hasher::new();
    let mut f = File::open(path)?;
    let n = io::copy(&mut f, &mut h)?;
    Ok((n, h.finalize().to_hex().to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Write;

    fn read(path: &Path) -> (Vec<u8>, SourceDigest) {
        let mut s = Source::open(path).unwrap();
        let mut out = Vec::new();
        for_each_chunk(
            &mut s,
            3,
            |e| e,
            |c, _| {
                out.extend_from_slice(c);
                Ok(())
            },
        )
        .unwrap();
        (out, s.finish().unwrap())
    }

    #[test]
    fn plain_gzip_zstd_read_the_same_and_hash_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let data = b"01   -24.74  14.23  16.78   0.5225-0.7601-0.2656 0.2805\r\n".repeat(100);
        let plain = dir.path().join("a.log");
        std::fs::write(&plain, &data).unwrap();
        let gz = dir.path().join("a.log.gz");
        let mut e = flate2::write::GzEncoder::new(File::create(&gz).unwrap(), flate2::Compression::default());
        e.write_all(&data).unwrap();
        e.finish().unwrap();
        let zst = dir.path().join("whatever.name");
        std::fs::write(&zst, zstd::encode_all(&data[..], 3).unwrap()).unwrap();
        for (p, c) in [
            (&plain, Compression::None),
            (&gz, Compression::Gzip),
            (&zst, Compression::Zstd),
        ] {
            let (out, digest) = read(p);
            assert_eq!(out, data);
            assert_eq!(digest.compression, c);
            assert_eq!((digest.bytes, digest.blake3), hash_file(p).unwrap());
        }
    }

    #[test]
    fn empty_file() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("empty");
        std::fs::write(&p, b"").unwrap();
        let (out, d) = read(&p);
        assert!(out.is_empty());
        assert_eq!(d.bytes, 0);
    }
}

//! Values by a small integer key, such as the summaries' distance bins (`⌊r / bin⌋`): a
//! slot array over a window of keys around the first one met, and an ordered map for keys
//! beyond it (a NaN distance gives bin 0, an infinite one `i64::MAX`). Each row of a long
//! session finds its bin here in a few instructions, where a `BTreeMap` walked its nodes
//! for every row (its search and entries 11 % of the 500-session summaries' samples, by
//! `perf record`).

use std::collections::BTreeMap;

/// Keys held in slots: from 512 below the first key met to 511 above it.
const WINDOW: usize = 1024;

/// Values by key; [`BinMap::into_sorted`] gives them in ascending key order, as a
/// `BTreeMap` would.
#[derive(Debug)]
pub struct BinMap<T> {
    /// The key of slot 0, once a key was met.
    low: Option<i64>,
    slots: Vec<Option<T>>,
    far: BTreeMap<i64, T>,
}

impl<T> Default for BinMap<T> {
    fn default() -> BinMap<T> {
        BinMap {
            low: None,
            slots: Vec::new(),
            far: BTreeMap::new(),
        }
    }
}

impl<T> BinMap<T> {
    pub fn new() -> BinMap<T> {
        BinMap::default()
    }

    /// The slot of `key`, if in the window.
    fn slot(&self, key: i64) -> Option<usize> {
        let d = key.checked_sub(self.low?)?;
        usize::try_from(d).ok().filter(|&d| d < WINDOW)
    }

    /// The value of `key`, made by `make` the first time.
    #[inline]
    pub fn get_or_insert_with(&mut self, key: i64, make: impl FnOnce() -> T) -> &mut T {
        if self.low.is_none() {
            self.low = Some(key.saturating_sub(WINDOW as i64 / 2));
            self.slots.resize_with(WINDOW, || None);
        }
        match self.slot(key) {
            Some(s) => self.slots[s].get_or_insert_with(make),
            None => self.far.entry(key).or_insert_with(make),
        }
    }

    /// Every key and its value, ascending.
    pub fn into_sorted(self) -> Vec<(i64, T)> {
        let low = self.low.unwrap_or(0);
        let mut out: Vec<(i64, T)> = Vec::with_capacity(self.far.len() + 16);
        let mut far = self.far.into_iter().peekable();
        while let Some((k, v)) = far.next_if(|(k, _)| *k < low) {
            out.push((k, v));
        }
        for (s, v) in self.slots.into_iter().enumerate() {
            if let Some(v) = v {
                out.push((low + s as i64, v));
            }
        }
        out.extend(far);
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_same_keys_and_values_in_the_same_order_as_an_ordered_map() {
        let mut rng = crate::common::random::Rng::new(9);
        let mut keys: Vec<i64> = (0..5000).map(|_| rng.range(-40.0, 60.0).floor() as i64).collect();
        // far from the first key, both sides, and the extremes
        keys.extend([
            5000,
            -3000,
            i64::MAX,
            i64::MIN,
            0,
            511 + keys[0],
            -512 + keys[0],
            512 + keys[0],
        ]);
        keys.extend((0..500).map(|_| rng.range(-1e6, 1e6).floor() as i64));
        let mut map = BinMap::new();
        let mut want: BTreeMap<i64, Vec<usize>> = BTreeMap::new();
        for (i, &k) in keys.iter().enumerate() {
            map.get_or_insert_with(k, Vec::new).push(i);
            want.entry(k).or_default().push(i);
        }
        let got = map.into_sorted();
        assert_eq!(got, want.into_iter().collect::<Vec<_>>());
        assert!(BinMap::<u8>::new().into_sorted().is_empty());
    }
}

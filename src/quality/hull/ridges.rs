//! Keys of the ridges through a new point, for pairing the builder's new
//! faces: a ridge's vertices other than the apex, exactly, and the table
//! slot a key starts from.
//!
//! Owns: the keys and the table's entry. Does not own: the pairing itself
//! (`builder`).

use super::D;

/// One slot of the table that pairs new faces across their shared ridges.
#[derive(Clone, Copy, Default)]
pub(super) struct Link {
    /// The ridge's vertices other than the apex ([`bit_keys`],
    /// [`sorted_keys`]): the ridge itself, so equal keys are the same ridge.
    pub(super) key: u128,
    /// The expansion that wrote it (older entries are empty slots).
    pub(super) stamp: u32,
    /// The face and the slot of the vertex its ridge leaves out.
    pub(super) face: u32,
    pub(super) slot: u8,
}

/// The key of a link already matched (no ridge has it: vertex indices stay
/// below `u32::MAX / 2`).
pub(super) const SPENT: u128 = u128::MAX;

/// The keys of a new face's five ridges through `apex`, each with the slot
/// of the vertex it leaves out: the ridge's other four vertices as bits of
/// a mask (for at most 128 points). `None` unless the apex is a vertex once.
#[inline]
pub(super) fn bit_keys(verts: &[u32; D], apex: u32) -> Option<[(u8, u128); D - 1]> {
    let mut all = 0u128;
    for &v in verts {
        all |= 1u128 << v;
    }
    all &= !(1u128 << apex);
    let mut keys = [(0u8, 0u128); D - 1];
    let mut m = 0;
    for (j, &v) in verts.iter().enumerate() {
        if v != apex {
            *keys.get_mut(m)? = (j as u8, all & !(1u128 << v));
            m += 1;
        }
    }
    (m == D - 1 && all.count_ones() == (D - 1) as u32).then_some(keys)
}

/// [`bit_keys`] for any number of points: the four vertices in increasing
/// order, 32 bits each.
pub(super) fn sorted_keys(verts: &[u32; D], apex: u32) -> Option<[(u8, u128); D - 1]> {
    let mut others = [(0u32, 0u8); D - 1];
    let mut m = 0;
    for (j, &v) in verts.iter().enumerate() {
        if v == apex {
            continue;
        }
        if m == D - 1 {
            return None;
        }
        let mut i = m;
        while i > 0 && others[i - 1].0 > v {
            others[i] = others[i - 1];
            i -= 1;
        }
        others[i] = (v, j as u8);
        m += 1;
    }
    if m != D - 1 {
        return None;
    }
    let mut keys = [(0u8, 0u128); D - 1];
    for (drop, key) in keys.iter_mut().enumerate() {
        let packed = others
            .iter()
            .enumerate()
            .filter(|&(i, _)| i != drop)
            .fold(0u128, |k, (_, &(v, _))| (k << 32) | u128::from(v));
        *key = (others[drop].1, packed);
    }
    Some(keys)
}

/// The table slot where the search for `key` starts, in a table of
/// `1 << bits` slots.
#[inline]
pub(super) fn slot_of(key: u128, bits: u32) -> usize {
    let h = ((key as u64) ^ ((key >> 64) as u64).wrapping_mul(0xBF58_476D_1CE4_E5B9))
        .wrapping_mul(0x9E37_79B9_7F4A_7C15);
    (h >> (64 - bits)) as usize
}

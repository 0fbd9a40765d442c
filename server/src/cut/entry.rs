//! One entry of a mirrored cut: a node's breadth-first index, the margins within which its
//! last verdict holds (see [`super::coherence`]) and a few flags, packed into 12 bytes.

use super::coherence::Margins;

/// One node of the cut: 12 bytes, so the per-update pass streams through as little memory as
/// possible (it reads every entry of every client's cut each update, and that read was the
/// larger part of its time). The heap id is the model's `node_id(index)`, looked up only for
/// nodes that change. The margins are kept as the upper 16 bits of an f32 ([`Short`]), rounded
/// towards the safe side: a margin down, the distance up.
#[derive(Clone, Copy, Debug)]
pub(super) struct CutEntry {
    /// Breadth-first index: left children are odd, right children even (the archive's rule).
    pub index: u32,
    /// How far the node may move in camera space from that pose before the verdicts below
    /// could change; 0 for a node to test next time (new in the cut, a split candidate).
    view_margin: Short,
    /// How far the eye may move from that pose before they could change.
    eye_margin: Short,
    /// The largest distance from the pivot the margins depend on (the node's centre, or its
    /// parent's).
    dist: Short,
    /// The update (`Coherence` epoch, modulo 256) whose pose the margins were measured
    /// against. Every pass visits every entry and tests one older than `coherence::POSES`
    /// updates, so an epoch is never older than 256.
    pub epoch: u8,
    flags: u8,
}

const _: () = assert!(size_of::<CutEntry>() == 12);

/// Culled or below the merge threshold, as last tested.
const MERGEABLE: u8 = 1;
/// A right child whose pair is mergeable but whose parent is large: while the margins hold,
/// so does that, and the pair is not offered to its parent again.
const PARENT_LARGE: u8 = 2;
/// The node has no children. Kept in the entry so a test never reads the model's child array
/// (at ~400 K cut nodes of a 2 M-node model, that read is a cache miss per tested node).
const LEAF: u8 = 4;

/// A non-negative f32 kept in its upper 16 bits (sign, exponent, 7 mantissa bits: 0.8 %
/// relative precision, the full range and infinity).
#[derive(Clone, Copy, Debug, PartialEq)]
struct Short(u16);

impl Short {
    const ZERO: Short = Short(0);
    const INFINITY: Short = Short(0x7f80);

    /// Rounded towards zero; NaN and negatives become 0.
    #[inline]
    fn down(v: f32) -> Short {
        // `!(v > 0)` also catches NaN.
        if !(v > 0.0) {
            return Short::ZERO;
        }
        Short((v.to_bits() >> 16) as u16)
    }

    /// Rounded up (to infinity when nothing larger fits); NaN becomes infinity.
    #[inline]
    fn up(v: f32) -> Short {
        if !(v > 0.0) {
            return if v.is_nan() {
                Short::INFINITY
            } else {
                Short::ZERO
            };
        }
        let bits = v.to_bits();
        let high = (bits >> 16) as u16;
        if bits & 0xffff == 0 || high >= Short::INFINITY.0 {
            Short(high.min(Short::INFINITY.0))
        } else {
            Short(high + 1)
        }
    }

    #[inline]
    fn get(self) -> f32 {
        f32::from_bits(u32::from(self.0) << 16)
    }
}

impl CutEntry {
    /// A node new in the cut, to be tested next time; `leaf`: it has no children.
    pub fn new(index: u32, leaf: bool) -> Self {
        CutEntry {
            index,
            view_margin: Short::ZERO,
            eye_margin: Short::ZERO,
            dist: Short::ZERO,
            epoch: 0,
            flags: if leaf { LEAF } else { 0 },
        }
    }

    #[inline]
    pub fn is_leaf(&self) -> bool {
        self.flags & LEAF != 0
    }

    #[inline]
    pub fn view_margin(&self) -> f32 {
        self.view_margin.get()
    }

    #[inline]
    pub fn eye_margin(&self) -> f32 {
        self.eye_margin.get()
    }

    #[inline]
    pub fn dist(&self) -> f32 {
        self.dist.get()
    }

    #[inline]
    fn set_flag(&mut self, flag: u8, on: bool) {
        self.flags = (self.flags & !flag) | if on { flag } else { 0 };
    }

    #[inline]
    pub fn mergeable(&self) -> bool {
        self.flags & MERGEABLE != 0
    }

    #[inline]
    pub fn set_mergeable(&mut self, on: bool) {
        self.set_flag(MERGEABLE, on);
    }

    #[inline]
    pub fn parent_large(&self) -> bool {
        self.flags & PARENT_LARGE != 0
    }

    #[inline]
    pub fn set_parent_large(&mut self, on: bool) {
        self.set_flag(PARENT_LARGE, on);
    }

    /// Forgets the margins: the node is tested next time.
    #[inline]
    pub fn clear_margins(&mut self) {
        self.view_margin = Short::ZERO;
    }

    #[inline]
    pub fn margins(&self) -> Margins {
        Margins {
            view: self.view_margin(),
            eye: self.eye_margin(),
            dist: self.dist(),
        }
    }

    /// Records margins measured against the pose of `epoch`, each rounded to the safe side.
    #[inline]
    pub fn set_margins(&mut self, epoch: u8, m: Margins) {
        self.epoch = epoch;
        self.view_margin = Short::down(m.view);
        self.eye_margin = Short::down(m.eye);
        self.dist = Short::up(m.dist);
    }

    /// A right child (heap id odd): the second of a sibling pair.
    #[inline]
    pub fn is_right_child(&self) -> bool {
        self.index != 0 && self.index & 1 == 0
    }
}

#[cfg(test)]
mod short_tests {
    use super::Short;

    #[test]
    fn short_floats_round_to_the_safe_side() {
        for v in [1e-30f32, 0.001, 0.1, 1.0, 3.3, 1234.567, 6.5e37, f32::MAX] {
            let (down, up) = (Short::down(v).get(), Short::up(v).get());
            assert!(
                down <= v && down >= v * (1.0 - 1.0 / 128.0),
                "{v}: down {down}"
            );
            assert!(
                up >= v && (up <= v * (1.0 + 1.0 / 128.0) || up.is_infinite()),
                "{v}: up {up}"
            );
        }
        // Exact values stay exact; infinity survives; NaN and negatives go to the safe end.
        assert_eq!((Short::down(0.5).get(), Short::up(0.5).get()), (0.5, 0.5));
        assert_eq!(Short::down(f32::INFINITY).get(), f32::INFINITY);
        assert_eq!(Short::up(f32::INFINITY).get(), f32::INFINITY);
        assert_eq!(Short::down(f32::NAN).get(), 0.0);
        assert_eq!(Short::up(f32::NAN).get(), f32::INFINITY);
        assert_eq!((Short::down(-1.0).get(), Short::up(-1.0).get()), (0.0, 0.0));
    }
}

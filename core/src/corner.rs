//! The four corners of the car, always in the order fl, fr, rl, rr.

/// Number of corners.
pub const CORNERS: usize = 4;

/// One corner.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(usize)]
pub enum Corner {
    /// Front left.
    Fl,
    /// Front right.
    Fr,
    /// Rear left.
    Rl,
    /// Rear right.
    Rr,
}

impl Corner {
    /// All corners in array order.
    pub const ALL: [Corner; CORNERS] = [Corner::Fl, Corner::Fr, Corner::Rl, Corner::Rr];

    /// Its short name.
    pub fn name(self) -> &'static str {
        match self {
            Corner::Fl => "fl",
            Corner::Fr => "fr",
            Corner::Rl => "rl",
            Corner::Rr => "rr",
        }
    }
}

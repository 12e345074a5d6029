//! The car FMU's outputs: every signal a plant FMU may give
//! (`skyloop_fmu::SIGNALS`), so that an exported car imports back whole.

pub use skyloop_fmu::SIGNALS as OUTPUTS;

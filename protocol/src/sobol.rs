//! INTERFACE STUB — the protocol helper writes the Sobol sequence.

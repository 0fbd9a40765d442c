//! INTERFACE STUB — the protocol helper writes the angle quantizers and lookup tables.

//! Renderer tests on whatever adapter the machine has (lavapipe in CI); without one they say
//! so and return.

mod fixtures;
mod gpu_generation;
mod images;

//! Seed 000 inference from the photographs themselves, without the neural networks: so far the
//! masks' visual hull, a closed first surface that `idr train --init hull` starts from.

pub mod hull;

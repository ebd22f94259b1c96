//! The learners' random numbers: the workspace's SplitMix64 ([`cautraj_core::rng`]).

pub use cautraj_core::rng::SplitMix64;

//! olx-tasks: the benchmark scenes as environments.
//!
//! Not built yet. This crate will hold `PushT` (variants M and D), `FurnitureOneLeg`,
//! `GearInsertion`, `Kitchen` and the ARX-5 bimanual scenes (`SinglePillDispense`,
//! `SlipIntoBaggie`), each with its reset distribution, observation and action specs,
//! success test and time limit, on top of `olx-core`'s MuJoCo wrapper and the MJCF files
//! under `models/`.

//! olx-tasks: the benchmark scenes as environments.
//!
//! - [`pusht`]: Push-T (variants M and D) on `models/pusht.xml`.
//! - [`gear`]: GearInsertion (Panda, OSC, 30 Hz) on `models/gear_insertion.xml`.
//! - [`camera`]: image observations (feature `render`) shared by the scenes.
//!
//! Still to come: `FurnitureOneLeg`, `Kitchen` and the ARX-5 bimanual scenes
//! (`SinglePillDispense`, `SlipIntoBaggie`), each with its reset distribution, observation and
//! action specs, success test and time limit, on top of `olx-core`'s MuJoCo wrapper.

pub mod camera;
pub mod furniture;
pub mod gear;
pub mod kitchen;
pub mod pusht;

//! olx-tasks: the benchmark scenes as environments.
//!
//! - [`pusht`]: Push-T (variants M and D) on `models/pusht.xml`.
//! - [`gear`]: GearInsertion (Panda, OSC, 30 Hz) on `models/gear_insertion.xml`.
//! - [`furniture`]: FurnitureSimOneLeg (Panda, OSC, 0.05 s steps, a helical stud coupling) on
//!   `models/furniture_one_leg.xml`.
//! - [`kitchen`]: Franka Kitchen (position servos, 12.5 Hz joint-velocity actions, seven
//!   subtasks, a 4-subtask plan per episode) on `models/kitchen.xml`.
//! - [`camera`]: image observations (feature `render`) shared by the scenes.
//! - [`panda`]: the robot include and controller-error mapping the Panda scenes share.
//!
//! Still to come: the ARX-5 bimanual scenes (`SinglePillDispense`, `SlipIntoBaggie`).

pub mod camera;
pub mod furniture;
pub mod gear;
pub mod kitchen;
pub mod panda;
pub mod pusht;

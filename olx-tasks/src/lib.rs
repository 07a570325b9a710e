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
//! - [`arx5`]: the two ARX-5 arms (`models/arx5_bimanual.xml`), the hardware control stack
//!   (10 Hz delta-pose actions, 125 Hz interpolation, IK, joint PD with gravity compensation)
//!   and the paper's two real-robot tasks on them: SinglePillDispense ([`arx5::pill`]) and
//!   SlipIntoBaggie ([`arx5::baggie`], the slip a composite cloth).

pub mod arx5;
pub mod camera;
pub mod furniture;
pub mod gear;
pub mod kitchen;
pub mod panda;
pub mod pusht;

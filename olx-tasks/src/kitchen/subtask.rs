//! The seven Kitchen subtasks, their goals and success test, and the per-episode plan of four
//! (relay-policy-learning's `BONUS_THRESH` test and the authors' plan encoding).
//!
//! A subtask is *done* when the Euclidean distance between its joints' positions (entries of
//! the 30-D `qpos`, see [`Subtask::qpos_indices`]) and its goal is below [`GOAL_THRESHOLD`]
//! (0.3, in the joints' mixed units: rad, m, and for the kettle its free joint's position and
//! quaternion). An episode succeeds when [`SUCCESS_COUNT`] (4) distinct subtasks have been done
//! at some time, in any order.

use olx_core::env::EnvError;
use rand::seq::SliceRandom;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// Distance below which a subtask counts as done (`BONUS_THRESH`).
pub const GOAL_THRESHOLD: f64 = 0.3;
/// Distinct subtasks an episode must achieve to succeed.
pub const SUCCESS_COUNT: usize = 4;
/// Subtasks in a plan.
pub const PLAN_LEN: usize = 4;
/// Number of subtasks.
pub const NUM_SUBTASKS: usize = 7;
/// Length of the plan's one-hot encoding (4 slots × 7 ids).
pub const PLAN_ONE_HOT_LEN: usize = PLAN_LEN * NUM_SUBTASKS;

/// One Kitchen subtask. The discriminant is the authors' id in the plan encoding.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Subtask {
    /// Open the microwave door (joint `microwave` to −0.75 rad).
    Microwave = 0,
    /// Move the kettle from the front-left to the back-left burner.
    Kettle = 1,
    /// Slide the slide-cabinet door open (joint `slide_cabinet` to 0.37 m).
    Slide = 2,
    /// Flip the light switch (switch −0.69 rad, light −0.05 m).
    Light = 3,
    /// Turn the top-left knob (`knob_Joint_4`, −0.92 rad) and so its burner.
    TopKnob = 4,
    /// Turn the bottom-left knob (`knob_Joint_2`, −0.88 rad) and so its burner.
    BottomKnob = 5,
    /// Open the hinge cabinet's right door (`right_hinge_cabinet` to 1.45 rad; the left door's
    /// goal is 0).
    Hinge = 6,
}

impl Subtask {
    /// All subtasks, by id.
    pub const ALL: [Subtask; NUM_SUBTASKS] = [
        Subtask::Microwave,
        Subtask::Kettle,
        Subtask::Slide,
        Subtask::Light,
        Subtask::TopKnob,
        Subtask::BottomKnob,
        Subtask::Hinge,
    ];

    /// The id (0–6) of the plan encoding.
    pub fn id(self) -> usize {
        self as usize
    }

    /// The subtask with this id; `None` above 6.
    pub fn from_id(id: usize) -> Option<Subtask> {
        Subtask::ALL.get(id).copied()
    }

    /// The authors' name (`"microwave"`, `"kettle"`, `"slide"`, `"light"`, `"topknob"`,
    /// `"bottomknob"`, `"hinge"`).
    pub fn name(self) -> &'static str {
        match self {
            Subtask::Microwave => "microwave",
            Subtask::Kettle => "kettle",
            Subtask::Slide => "slide",
            Subtask::Light => "light",
            Subtask::TopKnob => "topknob",
            Subtask::BottomKnob => "bottomknob",
            Subtask::Hinge => "hinge",
        }
    }

    /// The subtask's entries of the 30-D `qpos` (layout in [`super`]).
    pub fn qpos_indices(self) -> &'static [usize] {
        match self {
            Subtask::Microwave => &[22],
            Subtask::Kettle => &[23, 24, 25, 26, 27, 28, 29],
            Subtask::Slide => &[19],
            Subtask::Light => &[17, 18],
            Subtask::TopKnob => &[15, 16],
            Subtask::BottomKnob => &[11, 12],
            Subtask::Hinge => &[20, 21],
        }
    }

    /// The goal of those entries (same order as [`Subtask::qpos_indices`]).
    pub fn goal(self) -> &'static [f64] {
        match self {
            Subtask::Microwave => &[-0.75],
            Subtask::Kettle => &[-0.23, 0.75, 1.62, 0.99, 0.0, 0.0, -0.06],
            Subtask::Slide => &[0.37],
            Subtask::Light => &[-0.69, -0.05],
            Subtask::TopKnob => &[-0.92, -0.01],
            Subtask::BottomKnob => &[-0.88, -0.01],
            Subtask::Hinge => &[0.0, 1.45],
        }
    }

    /// Distance of `qpos` (the full 30-D vector) from this subtask's goal.
    ///
    /// # Panics
    /// If `qpos` has fewer than 30 entries.
    pub fn distance(self, qpos: &[f64]) -> f64 {
        self.qpos_indices()
            .iter()
            .zip(self.goal())
            .map(|(&i, g)| (qpos[i] - g).powi(2))
            .sum::<f64>()
            .sqrt()
    }

    /// Whether `qpos` (30-D) is within [`GOAL_THRESHOLD`] of this subtask's goal.
    ///
    /// # Panics
    /// If `qpos` has fewer than 30 entries.
    pub fn is_done(self, qpos: &[f64]) -> bool {
        self.distance(qpos) < GOAL_THRESHOLD
    }
}

/// A set of subtasks (bit `id` set for each member).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct SubtaskSet(pub u8);

impl SubtaskSet {
    /// The subtasks done in `qpos` (30-D).
    ///
    /// # Panics
    /// If `qpos` has fewer than 30 entries.
    pub fn done_in(qpos: &[f64]) -> SubtaskSet {
        let mut set = SubtaskSet::default();
        for t in Subtask::ALL {
            if t.is_done(qpos) {
                set.insert(t);
            }
        }
        set
    }

    /// Adds `task`.
    pub fn insert(&mut self, task: Subtask) {
        self.0 |= 1 << task.id();
    }

    /// Whether `task` is in the set.
    pub fn contains(self, task: Subtask) -> bool {
        self.0 & (1 << task.id()) != 0
    }

    /// The union of two sets.
    pub fn union(self, other: SubtaskSet) -> SubtaskSet {
        SubtaskSet(self.0 | other.0)
    }

    /// Number of members.
    pub fn len(self) -> usize {
        self.0.count_ones() as usize
    }

    /// Whether the set is empty.
    pub fn is_empty(self) -> bool {
        self.0 == 0
    }

    /// Flags by id (1.0 for members, 0.0 otherwise).
    pub fn flags(self) -> [f64; NUM_SUBTASKS] {
        Subtask::ALL.map(|t| if self.contains(t) { 1.0 } else { 0.0 })
    }
}

/// The episode's success test: at least [`SUCCESS_COUNT`] distinct subtasks achieved.
pub fn is_success(achieved: SubtaskSet) -> bool {
    achieved.len() >= SUCCESS_COUNT
}

/// The four distinct subtasks of an episode, in order.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct Plan(pub [Subtask; PLAN_LEN]);

impl Plan {
    /// A plan of four distinct subtasks. Errors with [`EnvError::InvalidSpec`] if one repeats.
    pub fn new(tasks: [Subtask; PLAN_LEN]) -> Result<Plan, EnvError> {
        for i in 0..PLAN_LEN {
            if tasks[..i].contains(&tasks[i]) {
                return Err(EnvError::InvalidSpec {
                    name: "Plan".into(),
                    reason: format!("subtask {:?} appears twice in {tasks:?}", tasks[i]),
                });
            }
        }
        Ok(Plan(tasks))
    }

    /// The plan of the episode seeded by `seed`: four distinct subtasks drawn uniformly
    /// without replacement (a ChaCha8 shuffle of the seven, stream 0 of `seed`).
    pub fn sample(seed: u64) -> Plan {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut all = Subtask::ALL;
        all.shuffle(&mut rng);
        Plan([all[0], all[1], all[2], all[3]])
    }

    /// The plan that starts with `task`, then the first three other subtasks in id order
    /// (a subtask run alone: the stage advances once `task` is done and the arm is home).
    ///
    /// ```
    /// use olx_tasks::kitchen::{Plan, Subtask};
    ///
    /// let plan = Plan::starting_with(Subtask::Hinge);
    /// assert_eq!(plan.tasks()[0], Subtask::Hinge);
    /// assert_eq!(plan.tasks()[1], Subtask::Microwave);
    /// ```
    pub fn starting_with(task: Subtask) -> Plan {
        let mut tasks = [task; PLAN_LEN];
        let others = Subtask::ALL.into_iter().filter(|t| *t != task);
        for (slot, other) in tasks[1..].iter_mut().zip(others) {
            *slot = other;
        }
        Plan(tasks)
    }

    /// The subtasks in order.
    pub fn tasks(&self) -> &[Subtask; PLAN_LEN] {
        &self.0
    }

    /// The 28-D one-hot encoding: slot `k` (entries `7k..7k+7`) has a 1 at the id of the
    /// plan's `k`-th subtask (the authors' `subtask_sequence`).
    pub fn one_hot(&self) -> [f64; PLAN_ONE_HOT_LEN] {
        let mut v = [0.0; PLAN_ONE_HOT_LEN];
        for (k, t) in self.0.iter().enumerate() {
            v[k * NUM_SUBTASKS + t.id()] = 1.0;
        }
        v
    }

    /// Decodes [`Plan::one_hot`] (each slot's largest entry). Errors with
    /// [`EnvError::InvalidSpec`] for a wrong length or a repeated subtask.
    pub fn from_one_hot(v: &[f64]) -> Result<Plan, EnvError> {
        if v.len() != PLAN_ONE_HOT_LEN {
            return Err(EnvError::InvalidSpec {
                name: "Plan".into(),
                reason: format!("one-hot has {} entries, want {PLAN_ONE_HOT_LEN}", v.len()),
            });
        }
        let mut tasks = [Subtask::Microwave; PLAN_LEN];
        for (k, slot) in v.chunks(NUM_SUBTASKS).enumerate() {
            let mut best = 0;
            for (i, x) in slot.iter().enumerate() {
                if *x > slot[best] {
                    best = i;
                }
            }
            tasks[k] = Subtask::ALL[best];
        }
        Plan::new(tasks)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn goals_and_indices_have_the_same_length() {
        for t in Subtask::ALL {
            assert_eq!(t.qpos_indices().len(), t.goal().len(), "{t:?}");
            assert_eq!(Subtask::from_id(t.id()), Some(t));
        }
        assert_eq!(Subtask::from_id(7), None);
    }

    #[test]
    fn plan_round_trips_through_its_one_hot() {
        for seed in 0..50 {
            let p = Plan::sample(seed);
            assert_eq!(Plan::from_one_hot(&p.one_hot()).unwrap(), p);
            assert_eq!(p.one_hot().iter().sum::<f64>(), 4.0);
        }
        assert!(Plan::new([Subtask::Light; 4]).is_err());
    }
}

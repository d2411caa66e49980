//! The peg-insertion task of AV-ALOHA (docs/av-aloha.md §5.3, §6): the left gripper lifts the
//! socket, the right the peg, and the peg goes into the socket in the air until it reaches the
//! sensor "pin" at the socket's centre. Placement of the peg, the socket, the distractors and
//! the adverse object; the paper's light randomisation; the four reward stages.
//!
//! Frames: world frame for placement. Both bodies' origins are their centres: the peg's long
//! axis and the socket's bore run along body x.

pub mod expert;

use super::placement::{layout_with_variant, rng_for, uniform, PlacementBox, STREAM_OBJECTS};
use super::plan::ExpertPlan;
use super::{Contacts, Layout, ObjectPose, Task, TaskDef, TaskVariant};
use super::{SceneView, TaskDescriptor};
use crate::SimError;

/// The prompt stored as each episode's task (G's PROMPTS).
pub const PROMPT: &str = "insert peg into socket";
/// Reward stage of success.
pub const MAX_REWARD: u8 = 4;

/// Half extents of the peg (12 × 2 × 2 cm), metres.
pub const PEG_HALF_SIZE_M: [f64; 3] = [0.06, 0.01, 0.01];
/// Half length of the socket's bore along x, metres.
pub const SOCKET_HALF_LENGTH_M: f64 = 0.06;
/// Half outer width of the socket (its side plates' outer faces), metres.
pub const SOCKET_HALF_WIDTH_M: f64 = 0.022;
/// Half length of the pin along the bore (G's; the peg must enter 4 cm to touch it), metres.
pub const PIN_HALF_LENGTH_M: f64 = 0.02;

/// Peg placement range, world x and y, metres (z [`PEG_Z_M`], yaw 0).
pub const PEG_X_RANGE_M: (f64, f64) = (0.10, 0.20);
/// See [`PEG_X_RANGE_M`].
pub const PEG_Y_RANGE_M: (f64, f64) = (-0.10, 0.10);
/// Height of the peg's origin at reset: it rests on the table.
pub const PEG_Z_M: f64 = 0.01;
/// Socket placement range, world x and y, metres (z [`SOCKET_Z_M`], yaw 0).
pub const SOCKET_X_RANGE_M: (f64, f64) = (-0.20, -0.10);
/// See [`SOCKET_X_RANGE_M`].
pub const SOCKET_Y_RANGE_M: (f64, f64) = (-0.10, 0.10);
/// Height of the socket's origin at reset (the original's 0.021: its bottom plate 1 mm into
/// the table, which pushes it up as the episode starts).
pub const SOCKET_Z_M: f64 = 0.021;

/// Bodies the variants switch on, in the task file's order.
pub const OPTIONAL_OBJECTS: [&str; 4] = ["distractor1", "distractor2", "distractor3", "adverse"];
/// Where the distractors and the adverse object go: 8 cm from the peg, the socket and each
/// other.
pub const DISTRACTOR_BOX: PlacementBox =
    PlacementBox { x_m: (-0.2, 0.2), y_m: (-0.1, 0.1), min_dist_m: 0.08 };

/// The task's data.
pub const DESCRIPTOR: TaskDescriptor = TaskDescriptor {
    name: "peg-insertion",
    mjcf_file: "tasks/peg_insertion.xml",
    prompts: &[PROMPT],
    variants: &TaskVariant::ALL,
    max_reward: MAX_REWARD,
    // F's evaluation: 100 steps at 8.333 Hz.
    episode_duration_s: 12.0,
    state_bodies: &["peg", "hole"],
    optional_bodies: &OPTIONAL_OBJECTS,
    sensor_pairs: &[("peg", "pin")],
};

/// The task, as the registry holds it.
pub struct PegInsertion;

impl TaskDef for PegInsertion {
    fn descriptor(&self) -> &'static TaskDescriptor {
        &DESCRIPTOR
    }
    /// Samples a reset layout. Deterministic: a pure function of `(variant, seed)`.
    fn sample_layout(&self, variant: TaskVariant, seed: u64) -> Layout {
        let mut rng = rng_for(seed, STREAM_OBJECTS);
        let peg = [uniform(&mut rng, PEG_X_RANGE_M), uniform(&mut rng, PEG_Y_RANGE_M), PEG_Z_M];
        let socket = [uniform(&mut rng, SOCKET_X_RANGE_M), uniform(&mut rng, SOCKET_Y_RANGE_M), SOCKET_Z_M];
        let identity = [1.0, 0.0, 0.0, 0.0];
        let objects = vec![
            ObjectPose { name: "peg".into(), pos: peg, quat: identity },
            ObjectPose { name: "hole".into(), pos: socket, quat: identity },
        ];
        // Distances in 3-D, the placements' z included, as the original compares them.
        layout_with_variant(
            Task::PEG_INSERTION,
            variant,
            seed,
            objects,
            &[peg, socket],
            &DISTRACTOR_BOX,
            &DISTRACTOR_BOX,
        )
    }
    /// The groups of a geom called `name` (a bit mask).
    fn geom_groups(&self, name: &str) -> u64 {
        let group = match name {
            "peg" => PEG,
            "table" => TABLE,
            n if n.starts_with("hole-") => SOCKET,
            n if n.starts_with("right") => RIGHT_GRIPPER,
            n if n.starts_with("left") => LEFT_GRIPPER,
            _ => return 0,
        };
        1 << group
    }
    fn reward(&self, _layout: &Layout, contacts: &Contacts, _latches: &mut u64) -> u8 {
        reward(&Touches::from_contacts(contacts))
    }
    fn expert_plan(&self, _scene: &dyn SceneView) -> Result<ExpertPlan, SimError> {
        Ok(expert::plan())
    }
}

/// Geom groups of the reward (bits of [`geom_groups`]), by the original's name rules.
const PEG: u32 = 0;
const SOCKET: u32 = 1;
const TABLE: u32 = 2;
const RIGHT_GRIPPER: u32 = 3;
const LEFT_GRIPPER: u32 = 4;

/// What the reward reads from one state of the scene.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Touches {
    /// The right gripper touches the peg.
    pub right_peg: bool,
    /// The left gripper touches a plate of the socket.
    pub left_socket: bool,
    /// The peg touches the table.
    pub peg_table: bool,
    /// A plate of the socket touches the table.
    pub socket_table: bool,
    /// The peg touches a plate of the socket.
    pub peg_socket: bool,
    /// The peg overlaps the pin.
    pub peg_pin: bool,
}

impl Touches {
    /// What the reward reads from the scene's contacts and the pin's overlap.
    pub fn from_contacts(c: &Contacts) -> Touches {
        Touches {
            right_peg: c.touch(PEG, RIGHT_GRIPPER),
            left_socket: c.touch(SOCKET, LEFT_GRIPPER),
            peg_table: c.touch(PEG, TABLE),
            socket_table: c.touch(SOCKET, TABLE),
            peg_socket: c.touch(PEG, SOCKET),
            peg_pin: c.overlap(0),
        }
    }
}

/// The reward, 0..=4, as the original computes it (later true conditions overwrite earlier
/// ones): 1 the left gripper touches the socket and the right the peg; 2 … with both off the
/// table; 3 the peg touches the socket, both off the table; 4 the peg touches the pin.
pub fn reward(t: &Touches) -> u8 {
    let mut reward = 0;
    if t.left_socket && t.right_peg {
        reward = 1;
    }
    if t.left_socket && t.right_peg && !t.peg_table && !t.socket_table {
        reward = 2;
    }
    if t.peg_socket && !t.peg_table && !t.socket_table {
        reward = 3;
    }
    if t.peg_pin {
        reward = 4;
    }
    reward
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::task::placement::dist;

    #[test]
    fn reward_on_hand_made_touch_sets() {
        let none = Touches::default();
        assert_eq!(reward(&none), 0);
        let held = Touches { left_socket: true, right_peg: true, peg_table: true, ..none };
        assert_eq!(reward(&held), 1);
        assert_eq!(reward(&Touches { peg_table: false, ..held }), 2);
        assert_eq!(
            reward(&Touches { socket_table: true, peg_table: false, ..held }),
            1,
            "the socket on the table"
        );
        assert_eq!(reward(&Touches { peg_socket: true, ..none }), 3, "no grip needed, off the table");
        assert_eq!(reward(&Touches { peg_socket: true, socket_table: true, ..none }), 0);
        assert_eq!(reward(&Touches { peg_pin: true, peg_table: true, ..none }), 4, "the pin alone decides");
        let mut c = Contacts::default();
        c.add(PegInsertion.geom_groups("peg"), PegInsertion.geom_groups("hole-3"));
        c.set_overlap(0, true);
        let t = Touches::from_contacts(&c);
        assert!(t.peg_socket && t.peg_pin && !t.right_peg, "{t:?}");
    }

    #[test]
    fn layouts_respect_ranges_and_distances() {
        for seed in 0..300 {
            for variant in TaskVariant::ALL {
                let l = PegInsertion.sample_layout(variant, seed);
                let peg = l.object("peg").unwrap().pos;
                let socket = l.object("hole").unwrap().pos;
                assert!((0.10..0.20).contains(&peg[0]) && (-0.10..0.10).contains(&peg[1]) && peg[2] == 0.01);
                assert!((-0.20..-0.10).contains(&socket[0]) && (-0.10..0.10).contains(&socket[1]));
                assert_eq!(socket[2], 0.021);
                for o in &l.objects[2..] {
                    assert!(dist(o.pos, peg) > 0.08 && dist(o.pos, socket) > 0.08, "{variant} {seed}");
                }
            }
        }
        assert_eq!(
            PegInsertion.sample_layout(TaskVariant::Adverse, 5),
            PegInsertion.sample_layout(TaskVariant::Adverse, 5)
        );
    }
}

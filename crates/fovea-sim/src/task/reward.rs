//! What the tasks' rewards share: geom groups by the original's name rules, and rewards as
//! stages of facts about the scene's contacts, checked in order — the highest stage whose facts
//! all hold is the reward, as the original's sequence of overwriting `if`s computes it.

use super::Contacts;

/// How geoms join one of a task's reward groups (a bit of [`Contacts`]), by name.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum GeomRule {
    /// The geom called exactly this joins the group.
    Named(&'static str, u32),
    /// Every geom whose name starts with this joins the group.
    Prefixed(&'static str, u32),
}

/// The right gripper's group, the same in every task: any geom whose name starts with "right"
/// (its finger meshes and fingertip spheres; the robot's other geoms are unnamed). A task's own
/// groups are the ones below it.
pub const RIGHT_GRIPPER: u32 = 62;
/// The left gripper's group: names starting with "left".
pub const LEFT_GRIPPER: u32 = 63;

/// The groups (a bit mask) of a geom called `name`: the first of a task's `rules` it matches,
/// else a gripper's by its name's start, else none.
pub fn geom_groups(rules: &[GeomRule], name: &str) -> u64 {
    let task_group = rules.iter().find_map(|rule| match *rule {
        GeomRule::Named(n, group) if n == name => Some(group),
        GeomRule::Prefixed(p, group) if name.starts_with(p) => Some(group),
        _ => None,
    });
    let group = match task_group {
        Some(group) => group,
        None if name.starts_with("right") => RIGHT_GRIPPER,
        None if name.starts_with("left") => LEFT_GRIPPER,
        None => return 0,
    };
    1 << group
}

/// One fact about a state of the scene that a reward stage asks for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Fact {
    /// A geom of the first group touches one of the second.
    Touch(u32, u32),
    /// No geom of the first group touches one of the second.
    Apart(u32, u32),
    /// Sensor pair `k` overlaps.
    Overlap(usize),
    /// Sensor pair `k` does not overlap.
    Clear(usize),
    /// A latch (bits of the task's latches) is set.
    Latched(u64),
}

impl Fact {
    /// Whether the fact holds in `contacts` with `latches`.
    pub fn holds(self, contacts: &Contacts, latches: u64) -> bool {
        match self {
            Fact::Touch(a, b) => contacts.touch(a, b),
            Fact::Apart(a, b) => !contacts.touch(a, b),
            Fact::Overlap(k) => contacts.overlap(k),
            Fact::Clear(k) => !contacts.overlap(k),
            Fact::Latched(bits) => latches & bits == bits,
        }
    }
}

/// The reward of a staged task: the highest stage (1-based) whose facts all hold, 0 when none
/// does. `stages[k]` is stage k + 1.
pub fn staged_reward(stages: &[&[Fact]], contacts: &Contacts, latches: u64) -> u8 {
    stage_reached(
        &stages.iter().map(|facts| facts.iter().all(|f| f.holds(contacts, latches))).collect::<Vec<_>>(),
    )
}

/// The reward of hook-package and slot-insertion, 0..=4, as the original computes both: 1 both
/// grippers touch the `object`; 2 … and it is off the `table`; 3 it touches the `target`, off
/// the table; 4 sensor pair 0 (the object's pin in the target's) overlaps.
pub fn both_hands_to_target(contacts: &Contacts, object: u32, target: u32, table: u32) -> u8 {
    let held = [Fact::Touch(object, LEFT_GRIPPER), Fact::Touch(object, RIGHT_GRIPPER)];
    let stages: [&[Fact]; 4] = [
        &held,
        &[held[0], held[1], Fact::Apart(object, table)],
        &[Fact::Touch(object, target), Fact::Apart(object, table)],
        &[Fact::Overlap(0)],
    ];
    staged_reward(&stages, contacts, 0)
}

/// The highest stage (1-based) whose condition holds, 0 when none does: the original's checks in
/// stage order, a later true one overwriting an earlier one.
pub fn stage_reached(conditions: &[bool]) -> u8 {
    conditions.iter().rposition(|&holds| holds).map_or(0, |i| i as u8 + 1)
}

/// The reward `task` gives a state where the geoms of each pair in `touching` touch and the
/// sensor pairs in `overlapping` overlap, with `latches` (hand-made states for the tests).
#[cfg(test)]
pub(crate) fn reward_of(
    task: &dyn super::TaskDef,
    touching: &[(&str, &str)],
    overlapping: &[usize],
    latches: &mut u64,
) -> u8 {
    let mut c = Contacts::default();
    for (a, b) in touching {
        c.add(task.geom_groups(a), task.geom_groups(b));
    }
    for &k in overlapping {
        c.set_overlap(k, true);
    }
    task.reward(&task.sample_layout(super::TaskVariant::InDistribution, 0), &c, latches)
}

/// A right-gripper and a left-gripper geom name, for hand-made states.
#[cfg(test)]
pub(crate) const GRIPPERS: (&str, &str) = ("right_left_finger", "left_right_finger");

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_last_stage_that_holds_is_reached() {
        assert_eq!(stage_reached(&[]), 0);
        assert_eq!(stage_reached(&[false, false, false]), 0);
        assert_eq!(stage_reached(&[true, false, false]), 1);
        // A later stage overwrites the earlier ones, whether they hold or not.
        assert_eq!(stage_reached(&[true, true, false, true]), 4);
        assert_eq!(stage_reached(&[false, true, false]), 2);
    }

    #[test]
    fn names_join_the_first_rule_they_match_then_a_gripper() {
        let rules =
            [GeomRule::Named("table", 1), GeomRule::Prefixed("tube1-", 0), GeomRule::Prefixed("t", 2)];
        assert_eq!(geom_groups(&rules, "table"), 1 << 1, "the first rule wins");
        assert_eq!(geom_groups(&rules, "tube1-3"), 1 << 0);
        assert_eq!(geom_groups(&rules, "tube2-3"), 1 << 2);
        assert_eq!(geom_groups(&rules, "right_left_finger"), 1 << RIGHT_GRIPPER);
        assert_eq!(geom_groups(&rules, "left_right_finger"), 1 << LEFT_GRIPPER);
        assert_eq!(geom_groups(&rules, "wall"), 0);
        assert_eq!(geom_groups(&rules, ""), 0, "an unnamed geom");
    }

    #[test]
    fn no_task_rule_takes_a_grippers_group() {
        for task in super::super::REGISTRY {
            for rule in task.descriptor().geom_rules {
                let (GeomRule::Named(name, group) | GeomRule::Prefixed(name, group)) = *rule;
                assert!(group < RIGHT_GRIPPER, "{}: '{name}' in group {group}", task.descriptor().name);
            }
        }
    }

    #[test]
    fn stages_of_facts_by_hand() {
        let (object, table, target) = (0, 1, 2);
        let stages: [&[Fact]; 3] = [
            &[Fact::Touch(object, RIGHT_GRIPPER)],
            &[Fact::Touch(object, RIGHT_GRIPPER), Fact::Apart(object, table)],
            &[Fact::Touch(object, target), Fact::Clear(0), Fact::Latched(0b10)],
        ];
        let mut c = Contacts::default();
        assert_eq!(staged_reward(&stages, &c, 0), 0);
        c.add(1 << object, 1 << RIGHT_GRIPPER);
        assert_eq!(staged_reward(&stages, &c, 0), 2, "held, off the table");
        c.add(1 << table, 1 << object);
        assert_eq!(staged_reward(&stages, &c, 0), 1, "held, on the table");
        c.add(1 << target, 1 << object);
        assert_eq!(staged_reward(&stages, &c, 0b01), 1, "the latch is not set");
        assert_eq!(staged_reward(&stages, &c, 0b11), 3, "stage 3 overwrites, the table aside");
        c.set_overlap(0, true);
        assert_eq!(staged_reward(&stages, &c, 0b11), 1, "the sensor overlaps");
    }
}

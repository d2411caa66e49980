//! What every task's reset shares: seeded random streams, the distractor and adverse
//! placement rules and the paper's light randomisation (docs/av-aloha.md §6), as pure
//! functions of the seed.

use super::{Layout, LightSetting, ObjectPose, Task, TaskVariant};
use crate::geometry;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Random-number streams: one per concern, so that the task objects of a seed are the same in
/// every variant, and the variants only add their own draws. (The original draws from NumPy's
/// unseeded global generator, so its resets cannot be reproduced; ours can.)
pub const STREAM_OBJECTS: u64 = 0;
/// See [`STREAM_OBJECTS`].
pub const STREAM_DISTRACTORS: u64 = 1;
/// See [`STREAM_OBJECTS`].
pub const STREAM_LIGHTS: u64 = 2;
/// See [`STREAM_OBJECTS`].
pub const STREAM_PROMPT: u64 = 3;

/// The generator of `stream` for a reset `seed`.
pub fn rng_for(seed: u64, stream: u64) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(stream);
    rng
}

/// Which of `count` prompts the reset `seed` chooses: uniform, from its own stream (0 when
/// there is one, without a draw).
pub fn prompt_index(seed: u64, count: usize) -> usize {
    if count <= 1 {
        return 0;
    }
    rng_for(seed, STREAM_PROMPT).gen_range(0..count)
}

/// A uniform draw in `lo..hi`.
pub fn uniform(rng: &mut ChaCha8Rng, (lo, hi): (f64, f64)) -> f64 {
    rng.gen_range(lo..hi)
}

/// Distance between two placements (the original's 3-D norm; placements lie at z = 0).
pub fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

/// A yaw quaternion with the yaw uniform in [0, 2π).
pub fn random_yaw(rng: &mut ChaCha8Rng) -> [f64; 4] {
    geometry::yaw_quat(uniform(rng, (0.0, std::f64::consts::TAU)))
}

/// The distractor bodies of every task file, in order.
pub const DISTRACTORS: [&str; 3] = ["distractor1", "distractor2", "distractor3"];
/// The adverse body of the task files that have one.
pub const ADVERSE: &str = "adverse";
/// The bodies the variants switch on in a task file with distractors and an adverse object,
/// in the file's order.
pub const OPTIONAL_OBJECTS: [&str; 4] = [DISTRACTORS[0], DISTRACTORS[1], DISTRACTORS[2], ADVERSE];
/// Tries per distractor before the whole set is drawn again (the original's).
const DISTRACTOR_TRIES: usize = 50;

/// Where a task's distractors (or adverse object) may go: a box on the table (x, y ranges,
/// z = 0) and the distance they keep, strictly, from the task's objects and from each other.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlacementBox {
    /// World x range, metres.
    pub x_m: (f64, f64),
    /// World y range, metres.
    pub y_m: (f64, f64),
    /// Distance kept, metres.
    pub min_dist_m: f64,
}

impl PlacementBox {
    fn draw(&self, rng: &mut ChaCha8Rng) -> [f64; 3] {
        [uniform(rng, self.x_m), uniform(rng, self.y_m), 0.0]
    }
}

/// The three distractors, as the original places them: up to 50 tries per object, the whole
/// list restarting when one finds no place; all positions first, then the three yaws.
pub fn place_distractors(rng: &mut ChaCha8Rng, rule: &PlacementBox, avoid: &[[f64; 3]]) -> Vec<ObjectPose> {
    place_together(rng, rule, &DISTRACTORS, avoid)
}

/// Places the bodies `names` as the original places a list of objects: up to 50 tries per
/// object to keep the rule's distance from `avoid` and from those placed, the whole list
/// restarting when one finds no place; all positions first, then one random yaw each.
pub fn place_together(
    rng: &mut ChaCha8Rng,
    rule: &PlacementBox,
    names: &[&str],
    avoid: &[[f64; 3]],
) -> Vec<ObjectPose> {
    place_together_where(rng, rule, names, avoid, &|_| true)
}

/// [`place_together`] with one more rule a position must keep (slot-insertion's distance in y
/// from the stick).
pub fn place_together_where(
    rng: &mut ChaCha8Rng,
    rule: &PlacementBox,
    names: &[&str],
    avoid: &[[f64; 3]],
    keep: &dyn Fn([f64; 3]) -> bool,
) -> Vec<ObjectPose> {
    let mut placed: Vec<[f64; 3]> = Vec::new();
    while placed.len() < names.len() {
        let found = (0..DISTRACTOR_TRIES).find_map(|_| {
            let p = rule.draw(rng);
            let free = keep(p) && avoid.iter().chain(&placed).all(|q| dist(p, *q) > rule.min_dist_m);
            free.then_some(p)
        });
        match found {
            Some(p) => placed.push(p),
            None => placed.clear(),
        }
    }
    names
        .iter()
        .zip(placed)
        .map(|(n, pos)| ObjectPose { name: (*n).into(), pos, quat: random_yaw(rng) })
        .collect()
}

/// The adverse object, as the original places it: drawn until it keeps its distance (no
/// bound), then a yaw.
pub fn place_adverse(rng: &mut ChaCha8Rng, rule: &PlacementBox, avoid: &[[f64; 3]]) -> ObjectPose {
    place_adverse_where(rng, rule, avoid, &|_| true)
}

/// [`place_adverse`] with one more rule its position must keep.
pub fn place_adverse_where(
    rng: &mut ChaCha8Rng,
    rule: &PlacementBox,
    avoid: &[[f64; 3]],
    keep: &dyn Fn([f64; 3]) -> bool,
) -> ObjectPose {
    loop {
        let p = rule.draw(rng);
        if keep(p) && avoid.iter().all(|q| dist(p, *q) > rule.min_dist_m) {
            return ObjectPose { name: ADVERSE.into(), pos: p, quat: random_yaw(rng) };
        }
    }
}

/// Where a task's variants put what they add: the distractors' box, and the adverse object's.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct VariantBoxes {
    /// The distractors' box.
    pub distractors: PlacementBox,
    /// The adverse object's box.
    pub adverse: PlacementBox,
}

impl VariantBoxes {
    /// The distractors and the adverse object in one box, as most of the original's tasks do.
    pub const fn shared(placement: PlacementBox) -> Self {
        VariantBoxes { distractors: placement, adverse: placement }
    }
}

/// A free object at `pos_m` (world frame), upright: the identity orientation.
pub fn upright(name: &str, pos_m: [f64; 3]) -> ObjectPose {
    ObjectPose { name: name.into(), pos: pos_m, quat: [1.0, 0.0, 0.0, 0.0] }
}

/// A point on the table's plane `z_m`, x and y uniform in their ranges (x drawn first).
pub fn draw_xy(rng: &mut ChaCha8Rng, x_m: (f64, f64), y_m: (f64, f64), z_m: f64) -> [f64; 3] {
    let x = uniform(rng, x_m);
    [x, uniform(rng, y_m), z_m]
}

/// The layout of a reset of `task` in `variant`: the task's `objects` (placed from the objects
/// stream), then what the variant adds — the distractors or the adverse object in their
/// `boxes`, kept away from the positions in `avoid` — and the light (the paper's
/// randomisation, or the default).
pub fn layout_with_variant(
    task: Task,
    variant: TaskVariant,
    seed: u64,
    objects: Vec<ObjectPose>,
    avoid: &[[f64; 3]],
    boxes: &VariantBoxes,
) -> Layout {
    layout_with_variant_where(task, variant, seed, objects, avoid, boxes, &|_| true)
}

/// [`layout_with_variant`] whose distractors and adverse object also keep the rule `keep`.
#[allow(clippy::too_many_arguments)]
pub fn layout_with_variant_where(
    task: Task,
    variant: TaskVariant,
    seed: u64,
    mut objects: Vec<ObjectPose>,
    avoid: &[[f64; 3]],
    boxes: &VariantBoxes,
    keep: &dyn Fn([f64; 3]) -> bool,
) -> Layout {
    let mut rng = rng_for(seed, STREAM_DISTRACTORS);
    match variant {
        TaskVariant::Distractors => {
            objects.extend(place_together_where(&mut rng, &boxes.distractors, &DISTRACTORS, avoid, keep))
        }
        TaskVariant::Adverse => objects.push(place_adverse_where(&mut rng, &boxes.adverse, avoid, keep)),
        TaskVariant::InDistribution | TaskVariant::Lighting => {}
    }
    let light = if variant == TaskVariant::Lighting { paper_light(seed) } else { LightSetting::DEFAULT };
    Layout { task, variant, seed, objects, light, prompt: task.prompt(seed).into() }
}

/// The paper's light randomisation (`randomize_light` in H's sim_env): a spot light at x, y ∈
/// U[−0.3, 0.3], z 1.5, shining down; ambient U[0, 1] and diffuse U[0.1, 1] per channel.
pub fn paper_light(seed: u64) -> LightSetting {
    const XY_RANGE_M: (f64, f64) = (-0.3, 0.3);
    const Z_M: f64 = 1.5;
    let mut rng = rng_for(seed, STREAM_LIGHTS);
    let pos = [uniform(&mut rng, XY_RANGE_M), uniform(&mut rng, XY_RANGE_M), Z_M];
    let mut channels = |range| [0; 3].map(|_| uniform(&mut rng, range) as f32);
    let ambient = channels((0.0, 1.0));
    let diffuse = channels((0.1, 1.0));
    LightSetting { directional: false, pos, dir: LightSetting::DEFAULT.dir, ambient, diffuse }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn distances_by_hand() {
        assert_eq!(dist([0.0, 0.0, 0.0], [0.3, 0.4, 0.0]), 0.5);
    }

    #[test]
    fn placements_keep_their_distances_and_stay_in_the_box() {
        let rule = PlacementBox { x_m: (-0.1, 0.1), y_m: (0.0, 0.2), min_dist_m: 0.08 };
        let cube = [0.0, 0.1, 0.0];
        for seed in 0..200 {
            let mut rng = rng_for(seed, STREAM_DISTRACTORS);
            let d = place_distractors(&mut rng, &rule, &[cube]);
            assert_eq!(d.iter().map(|o| o.name.as_str()).collect::<Vec<_>>(), DISTRACTORS);
            for (i, o) in d.iter().enumerate() {
                assert!((-0.1..0.1).contains(&o.pos[0]) && (0.0..0.2).contains(&o.pos[1]));
                assert!(dist(o.pos, cube) > 0.08);
                assert!(d[i + 1..].iter().all(|p| dist(o.pos, p.pos) > 0.08));
            }
            let a = place_adverse(&mut rng, &rule, &[cube]);
            assert!(a.name == ADVERSE && dist(a.pos, cube) > 0.08);
        }
    }

    #[test]
    fn the_paper_light_is_a_spot_in_its_ranges() {
        for seed in 0..100 {
            let l = paper_light(seed);
            assert!(!l.directional && l.pos[2] == 1.5 && l.pos[0].abs() < 0.3 && l.pos[1].abs() < 0.3);
            assert!(l.ambient.iter().all(|c| (0.0..1.0).contains(c)));
            assert!(l.diffuse.iter().all(|c| (0.1..1.0).contains(c)));
        }
        assert_eq!(paper_light(3), paper_light(3));
    }
}

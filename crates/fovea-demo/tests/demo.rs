//! The demo pipeline end to end at the smallest size: every step runs, in order, and leaves
//! what the README says it leaves.

use fovea_demo::{DemoConfig, DemoEvent, DemoStep};
use fovea_policy::PolicyVariant;

#[test]
fn every_step_runs_in_order_and_leaves_its_files() {
    let out = std::env::temp_dir().join(format!("fovea-demo-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let config = DemoConfig {
        episodes: 1,
        image_size: (64, 48),
        policy_variant: PolicyVariant::parse("1obs").unwrap(),
        preset: "tiny".into(),
        steps: 2,
        eval_episodes: 1,
        published_weights: "../../docs/results/cpu-protocol/weights/crop+8obs.safetensors".into(),
        published_episodes: 1,
        ..DemoConfig::readme(out.clone())
    };
    let (mut steps, mut rendered, mut evaluated, mut teleop_saved, mut skipped) = (vec![], 0, 0, 0, vec![]);
    let summary = config
        .run(|e| match e {
            DemoEvent::Step(s) => steps.push(s),
            DemoEvent::Rendered { .. } => rendered += 1,
            DemoEvent::Run(fovea_eval::ablation::AblationEvent::Evaluated(_)) => evaluated += 1,
            DemoEvent::TeleopSaved { .. } => teleop_saved += 1,
            DemoEvent::PublishedSkipped(why) => skipped.push(why),
            _ => {}
        })
        .unwrap();
    use DemoStep::*;
    assert_eq!(steps, [Render, Collect, Validate, SimBench, Teleop, Train, Evaluate, Report, Published]);
    assert_eq!(rendered, 4, "thread-needle's four variants");
    assert_eq!(teleop_saved, 1);
    // Two checkpoints (half-way and the end) and the published weights.
    assert_eq!(evaluated, 3, "{skipped:?}");
    assert!(summary.contact_sheet.is_file());
    assert!(fovea_data::reader::Dataset::open(&summary.dataset).unwrap().validate().is_empty());
    assert!(
        summary.run.join("checkpoints/000002").is_dir()
            && summary.run.join("eval/000001/summary.json").is_file()
    );
    let report = std::fs::read_to_string(&summary.report).unwrap();
    assert!(report.contains("demonstration_with_gaze.png"), "{report}");
    let published = summary.published.expect("the published weights are thread-needle's");
    assert!(published.join("summary.json").is_file() && published.join("media").is_dir());
    assert!(out.join("teleop/meta/info.json").is_file());
    let _ = std::fs::remove_dir_all(&out);
}

//! Arguments shared by several subcommands.

use anyhow::Result;
use clap::builder::{PossibleValue, TypedValueParser};
use clap::Args;
use fovea_data::format::DatasetFormat;
use fovea_policy::train::Weights;
use fovea_policy::weights_file::StorageDtype;
use fovea_policy::{DenoiserHead, Numerics, PolicyVariant};
use fovea_sim::{Camera, Task, TaskVariant, VisualProfile};
use std::marker::PhantomData;
use std::str::FromStr;

/// A value parser for one of fovea's identities: the value arrives typed (parsed by the
/// library's `FromStr`, whose error names the valid values), and `--help` lists the names the
/// library gives, so that help cannot go stale when a task or variant is added.
pub struct Named<T> {
    names: fn() -> Vec<&'static str>,
    parsed: PhantomData<fn() -> T>,
}

impl<T> Clone for Named<T> {
    fn clone(&self) -> Self {
        Named { names: self.names, parsed: PhantomData }
    }
}

impl<T> TypedValueParser for Named<T>
where
    T: FromStr + Clone + Send + Sync + 'static,
    T::Err: std::fmt::Display,
{
    type Value = T;

    fn parse_ref(
        &self,
        cmd: &clap::Command,
        arg: Option<&clap::Arg>,
        value: &std::ffi::OsStr,
    ) -> Result<T, clap::Error> {
        // "a, b" splits into "a" and " b": spaces around a name are no part of it.
        let text = value.to_string_lossy();
        let text = text.trim();
        text.parse::<T>().map_err(|e| {
            let arg = arg
                .and_then(clap::Arg::get_long)
                .map_or_else(|| "the value".to_string(), |l| format!("'--{l}'"));
            clap::Error::raw(
                clap::error::ErrorKind::InvalidValue,
                format!("invalid value '{text}' for {arg}: {e}\n"),
            )
            .with_cmd(cmd)
        })
    }

    fn possible_values(&self) -> Option<Box<dyn Iterator<Item = PossibleValue> + '_>> {
        Some(Box::new((self.names)().into_iter().map(PossibleValue::new)))
    }
}

/// The names a type's values have, as its library gives them.
pub trait Names {
    /// Every name, in the library's order.
    fn names() -> Vec<&'static str>;
}

/// Implements [`Names`] for each `type => its names`.
macro_rules! names {
    ($($t:ty => $names:expr),* $(,)?) => {
        $(impl Names for $t {
            fn names() -> Vec<&'static str> {
                $names
            }
        })*
    };
}

names! {
    Task => Task::all().map(Task::name).collect(),
    TaskVariant => TaskVariant::ALL.map(TaskVariant::name).to_vec(),
    // The paper's six are listed; any `[crop+|downscaled+|state+]Nobs` parses.
    PolicyVariant => PolicyVariant::PAPER.to_vec(),
    Weights => Weights::ALL.map(Weights::name).to_vec(),
    VisualProfile => VisualProfile::ALL.map(VisualProfile::name).to_vec(),
    DatasetFormat => DatasetFormat::NAMES.to_vec(),
    DenoiserHead => DenoiserHead::NAMES.to_vec(),
    Numerics => Numerics::NAMES.to_vec(),
    StorageDtype => StorageDtype::NAMES.to_vec(),
}

/// The value parser of an argument of type `T`.
pub fn named<T: Names>() -> Named<T> {
    Named { names: T::names, parsed: PhantomData }
}

/// Which cameras to render, and at what size.
#[derive(Args, Clone)]
pub struct CameraArgs {
    /// Cameras: `all` or a comma-separated list (zed_cam_left, zed_cam_right, wrist_cam_left,
    /// wrist_cam_right, overhead_cam, worms_eye_cam). The policy needs zed_cam_left.
    #[arg(long, default_value = "all")]
    pub cameras: String,
    /// Image width, pixels.
    #[arg(long, default_value_t = 320)]
    pub width: u32,
    /// Image height, pixels.
    #[arg(long, default_value_t = 240)]
    pub height: u32,
}

impl CameraArgs {
    /// The parsed camera list.
    pub fn camera_list(&self) -> Result<Vec<Camera>> {
        Ok(Camera::parse_list(&self.cameras)?)
    }

    /// (width, height).
    pub fn size(&self) -> (u32, u32) {
        (self.width, self.height)
    }
}

/// A subcommand's arguments from the flags given, every other one at its `#[arg]` default.
#[cfg(test)]
pub fn args_from<T: clap::Args + clap::FromArgMatches>(
    flags: impl IntoIterator<Item = impl Into<std::ffi::OsString> + Clone>,
) -> Result<T> {
    let command = T::augment_args(clap::Command::new("fovea").no_binary_name(true));
    Ok(T::from_arg_matches(&command.try_get_matches_from(flags)?)?)
}

/// What a scripted collection did, in two lines.
pub fn print_collected(s: &fovea_data::collect::CollectSummary, out: &std::path::Path) {
    let p = s.progress;
    println!(
        "expert success {}/{} ({:.1} %); kept {} episode(s), {} in the dataset ({} frames) at {}",
        p.succeeded,
        p.tried,
        100.0 * p.succeeded as f64 / p.tried.max(1) as f64,
        p.kept,
        s.dataset_episodes,
        s.dataset_frames,
        out.display()
    );
    println!("{:.2} episodes/minute", 60.0 * p.tried as f64 / s.elapsed_s);
}

/// What a training run cost, in one line.
pub fn print_trained(summary: &fovea_policy::train::Summary, out: &std::path::Path) {
    println!(
        "trained {} steps in {:.0} s ({:.2} steps/s) on {}; peak memory {:.2} GiB ({}); run: {}",
        summary.steps,
        summary.wall_time_s,
        summary.steps_per_s,
        summary.device,
        summary.peak_memory_bytes as f64 / (1u64 << 30) as f64,
        summary.memory_kind,
        out.display()
    );
}

/// Sets torch's thread count: `threads`, or the default (one per core) when not given. Set in
/// either case, because libtorch's `set_num_threads` also fixes process-wide state — the count
/// that threads started later begin with, MKL's dynamic threading off — which an evaluation's
/// prediction threads set (fovea-eval `predict.rs`): set at start-up, it is the same before
/// and after them, so a training with evaluations and its resumption see the same settings.
pub fn set_torch_threads(threads: Option<i32>) {
    tch::set_num_threads(threads.unwrap_or_else(tch::get_num_threads).max(1));
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn arguments_from_flags_take_the_defaults_of_their_attributes() {
        let t: super::super::train::TrainArgs =
            args_from(["--dataset", "d", "--policy-variant", "1obs", "--preset", "cpu", "--out", "r"])
                .unwrap();
        assert_eq!(
            (t.policy_variant.to_string().as_str(), t.preset.as_str(), t.strip_length),
            ("1obs", "cpu", 1)
        );
        assert_eq!((t.seed, t.validate_every, t.device.as_str()), (0, 1000, "auto"));
        let e: super::super::eval::EvalArgs = args_from(["--checkpoint", "c", "--episodes", "3"]).unwrap();
        assert_eq!((e.episodes, e.execute, e.media), (3, 8, 2));
        assert_eq!(
            e.task_variants,
            [TaskVariant::InDistribution, TaskVariant::Distractors, TaskVariant::Adverse]
        );
        assert!(args_from::<super::super::eval::EvalArgs>(["--episodes", "x"]).is_err());
    }
}

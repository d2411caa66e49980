//! One reset, rendered and written down: every asked camera's image as `CAMERA.png`, the
//! reset's object poses as `layout.json` and, if asked, a contact sheet (`fovea sim render`,
//! the demo's scenes).

use crate::image::write_atomic;
use crate::{Camera, Env, EnvConfig, Image, SimError, Task, TaskVariant, VisualProfile};
use std::path::Path;

/// Renders `cameras` after the reset of `task` / `variant` / `seed` into `out` (created):
/// `CAMERA.png` each, `layout.json`, and with `sheet` `contact_sheet.png` (3 columns). Returns
/// the images in camera order.
#[allow(clippy::too_many_arguments)]
pub fn render_reset(
    task: Task,
    variant: TaskVariant,
    visual: VisualProfile,
    seed: u64,
    cameras: &[Camera],
    (width, height): (u32, u32),
    out: &Path,
    sheet: bool,
) -> Result<Vec<(Camera, Image)>, SimError> {
    let config = EnvConfig { task, visual, ..EnvConfig::policy() }
        .with_cameras(cameras.to_vec())
        .with_image_size(width, height);
    let mut env = Env::new(config)?;
    let obs = env.reset(seed, variant)?;
    std::fs::create_dir_all(out).map_err(|e| SimError::io("creating", out, e))?;
    let images: Vec<(Camera, Image)> = cameras.iter().map(|c| (*c, obs.images[c].clone())).collect();
    for (cam, img) in &images {
        img.save_png(&out.join(format!("{cam}.png")))?;
    }
    let layout = env.layout().ok_or(SimError::NotReset)?;
    let json = serde_json::to_string_pretty(layout).map_err(|e| SimError::InvalidConfig(e.to_string()))?;
    write_atomic(&out.join("layout.json"), json.as_bytes())?;
    if sheet {
        let tiles: Vec<Image> = images.iter().map(|(_, i)| i.clone()).collect();
        Image::tile(&tiles, 3, 4).save_png(&out.join("contact_sheet.png"))?;
    }
    Ok(images)
}

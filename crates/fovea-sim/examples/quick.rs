use fovea_sim::*;
fn main() -> Result<(), SimError> {
    let mut env = Env::new(EnvConfig::policy().with_cameras(Camera::ALL.to_vec()))?;
    std::fs::write("/tmp/fv/scene_distractors.xml", env.mjcf(Variant::Distractors)?).unwrap();
    let t = std::time::Instant::now();
    let obs = env.reset(7, Variant::Distractors)?;
    eprintln!("reset {:?}", t.elapsed());
    let imgs: Vec<Image> = obs.images.values().cloned().collect();
    Image::tile(&imgs, 3, 2).save_png(std::path::Path::new("/tmp/fv/rust_sheet.png"))?;
    let a = obs.state;
    let t = std::time::Instant::now();
    for _ in 0..10 { let s = env.step(&a)?; eprintln!("r {}", s.reward); }
    eprintln!("10 steps {:?}", t.elapsed());
    println!("{:?}", env.step(&a)?.observation.state);
    Ok(())
}

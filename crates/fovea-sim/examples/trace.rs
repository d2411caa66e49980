use fovea_sim::expert::GazingExpert;
use fovea_sim::gaze::GazeConfig;
use fovea_sim::{Env, EnvConfig, Variant};
fn main() {
    let seed: u64 = std::env::args().nth(1).map(|s| s.parse().unwrap()).unwrap_or(0);
    let mut env = Env::new(EnvConfig::policy().with_cameras(vec![])).unwrap();
    env.reset(seed, Variant::InDistribution).unwrap();
    let mut agent = GazingExpert::new(&env, seed, GazeConfig::default()).unwrap();
    loop {
        let (_, action) = agent.step(&env).unwrap();
        let step = env.step(&action).unwrap();
        let (n, nq) = env.body_pose("needle").unwrap();
        let m = fovea_sim::geometry::quat_to_mat(nq);
        let pitch = m[6].asin().to_degrees(); let yaw = m[3].atan2(m[0]).to_degrees();
        let w = env.body_pose("wall").unwrap().0;
        let r = env.site_pose("right_gripper").unwrap().0;
        let l = env.site_pose("left_gripper").unwrap().0;
        let s = step.observation.state;
        let (_, cm) = env.site_pose("middle_zed_camera_center").unwrap();
        print!("roll {:5.1} ", cm[7].asin().to_degrees());
        print!("pitch {:5.1} yaw {:5.1} ", pitch, yaw); println!("t {:.2} r {} thr {} needle [{:.3} {:.3} {:.3}] wall [{:.3} {:.3}] R [{:.3} {:.3} {:.3}] L [{:.3} {:.3} {:.3}] g {:.2} {:.2} cmd {:.2} {:.2}",
            env.time_s(), step.reward, env.threaded() as u8, n[0], n[1], n[2], w[0], w[1], r[0], r[1], r[2], l[0], l[1], l[2], s[6], s[13], action[6], action[13]);
        if step.done { break; }
    }
}

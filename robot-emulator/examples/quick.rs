use waylink_robot::{paths, sim::*};
fn main() {
    for (name, path) in [("rectangle", paths::rectangle()), ("trapezoid", paths::trapezoid())] {
        let r = simulate(&path, &SimConfig::default());
        println!("{name}: cte {:.3} vel {:.3} meas {:.3} meas100 {:.3} dur {:.2} len {:.1} reached {} ticks {}", r.metrics.avg_cross_track_error_mm, r.metrics.avg_velocity_error_mm_s, r.metrics.avg_measured_velocity_error_mm_s, r.avg_measured_velocity_error_100ms_mm_s, r.duration_s, r.path_length_mm, r.reached_all_waypoints, r.ticks);
        for slip in [0.01, 0.02, 0.05] {
            let c = SimConfig { realism: Realism { slip_right: slip, slip_left: slip/2.0, seed: 1, ..Default::default() }, ..SimConfig::default() };
            let r = simulate(&path, &c);
            println!("  slip {slip}: cte {:.3} vel {:.3}", r.metrics.avg_cross_track_error_mm, r.metrics.avg_velocity_error_mm_s);
        }
    }
    let t = std::time::Instant::now();
    let mut ticks = 0;
    for _ in 0..200 { ticks += simulate(&paths::trapezoid(), &SimConfig::default()).ticks; }
    println!("{:.1} Mticks/s", ticks as f64 / t.elapsed().as_secs_f64() / 1e6);
}

//! `robot-emulator`: a software e-puck.
//!
//! - `serve` runs the robot firmware behind a pseudo-terminal, a serial device or a TCP port,
//!   with the link paced at the baud rate and faults injected as asked.
//! - `sim` drives a path as fast as the CPU allows and prints the paper's metrics.
//! - `tune` tunes the controller gains; `calibrate` runs UMBmark on the simulator.

use std::io::Write;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand};
use tokio::sync::watch;
use waylink_firmware::Pose;
use waylink_firmware::params::RobotParams;
use waylink_host::logging::{self, LogFormat};
use waylink_host::paths;
use waylink_host::signal::shutdown_signal;
use waylink_host::umbmark::Geometry;
use waylink_robot::calibrate::CalibrateConfig;
use waylink_robot::link::spawn_robot;
use waylink_robot::options::{EmulatorOptions, OdometryErrors, apply_params, pose};
use waylink_robot::sim::{Realism, SimConfig, SimResult, path_start, simulate};
use waylink_robot::{plot, transport};

#[derive(Parser)]
#[command(
    name = "robot-emulator",
    version,
    about = "A software e-puck running the Kanayama waypoint controller"
)]
struct Cli {
    #[command(subcommand)]
    command: Commands,
    /// Log to standard error as text (coloured only on a terminal) or as one JSON object a
    /// line, for journald and log shippers. RUST_LOG filters the events (info when unset).
    #[arg(long, global = true, value_enum, default_value_t = LogFormat::Text)]
    log_format: LogFormat,
}

#[derive(Subcommand)]
enum Commands {
    /// Serve the robot firmware over a PTY, a serial device or TCP.
    Serve(ServeArgs),
    /// Simulate a path and print the tracking metrics.
    Sim(SimArgs),
    /// Tune (k1, k2, k3, v_max, omega_max) with MOPSO and print the Pareto front.
    Tune(TuneArgs),
    /// Run UMBmark on the simulator with systematic odometry errors, apply its correction and
    /// run it again; print the estimate next to the truth.
    Calibrate(CalibrateArgs),
}

#[derive(clap::Args)]
struct CalibrateArgs {
    /// The wheels' true geometry, unlike the robot's own.
    #[command(flatten)]
    odometry: OdometryErrors,
    /// Side L of the square, mm.
    #[arg(long, default_value_t = 400.0)]
    side: f64,
    /// Runs in each direction.
    #[arg(long, default_value_t = 5)]
    runs: usize,
    /// Each measured coordinate off by a uniform draw in ±this, mm.
    #[arg(long, default_value_t = 0.0)]
    measurement_noise_mm: f64,
    /// Fraction of right-wheel steps that slip, as `sim`'s.
    #[arg(long, default_value_t = 0.0)]
    slip_right: f64,
    /// Fraction of left-wheel steps that slip.
    #[arg(long, default_value_t = 0.0)]
    slip_left: f64,
    /// Seed of the slip and the measurement noise.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Override a robot parameter, NAME=VALUE (repeatable).
    #[arg(long = "param", value_name = "NAME=VALUE")]
    params: Vec<String>,
    /// Print one JSON object instead of text.
    #[arg(long)]
    json: bool,
}

#[derive(clap::Args)]
struct TuneArgs {
    /// `rectangle`, `trapezoid`, or a CSV or JSON file.
    #[arg(long, default_value = "trapezoid")]
    path: String,
    /// Simulated runs in all.
    #[arg(long, default_value_t = 20_000, value_parser = clap::value_parser!(u64).range(1..=10_000_000))]
    evaluations: u64,
    /// Swarm size.
    #[arg(long, default_value_t = 50, value_parser = clap::value_parser!(u64).range(1..=10_000))]
    particles: u64,
    /// Seed (the same seed gives the same front).
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Print the front as JSON instead of CSV.
    #[arg(long)]
    json: bool,
    /// Draw the front as SVG, with the knee marked.
    #[arg(long, value_name = "OUT.svg")]
    plot: Option<PathBuf>,
    /// Print only the knee's parameters, as the body of `PUT /api/robots/{name}/params`.
    #[arg(long)]
    apply: bool,
}

#[derive(clap::Args)]
#[group(id = "transport", required = true, multiple = false, args = ["pty", "serial", "tcp"])]
struct ServeArgs {
    /// Create a pseudo-terminal; the first line on stdout is `pty: <path>`.
    #[arg(long)]
    pty: bool,
    /// Serve an existing serial device (opened at --baud).
    #[arg(long, value_name = "PATH")]
    serial: Option<String>,
    /// Listen for one TCP client at a time.
    #[arg(long, value_name = "ADDR")]
    tcp: Option<SocketAddr>,
    #[command(flatten)]
    options: EmulatorOptions,
}

#[derive(clap::Args)]
struct SimArgs {
    /// `rectangle`, `trapezoid`, or a CSV (`x,y` header) or JSON (`{"waypoints":[..]}`) file.
    #[arg(long, default_value = "trapezoid")]
    path: String,
    /// Print one JSON object instead of text.
    #[arg(long)]
    json: bool,
    /// Run N times and report ticks per second.
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u32).range(1..))]
    repeat: Option<u32>,
    /// Write the trajectory (every control period) as CSV.
    #[arg(long, value_name = "OUT.csv")]
    trajectory: Option<PathBuf>,
    /// Draw the path, trajectory and velocity as SVG.
    #[arg(long, value_name = "OUT.svg")]
    plot: Option<PathBuf>,
    /// Override a robot parameter, NAME=VALUE (repeatable).
    #[arg(long = "param", value_name = "NAME=VALUE")]
    params: Vec<String>,
    /// Start pose x,y,theta (mm, mm, rad); by default the path's first waypoint, heading
    /// toward the second.
    #[arg(long, value_parser = pose)]
    start: Option<Pose>,
    /// Fraction of right-wheel steps that slip (true pose only).
    #[arg(long, default_value_t = 0.0)]
    slip_right: f64,
    /// Fraction of left-wheel steps that slip.
    #[arg(long, default_value_t = 0.0)]
    slip_left: f64,
    /// True start pose minus believed start pose: dx,dy,dtheta.
    #[arg(long, value_parser = pose)]
    start_error: Option<Pose>,
    /// Seed of the slip draws.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// The wheels' true geometry, unlike the robot's own (UMBmark's systematic errors).
    #[command(flatten)]
    odometry: OdometryErrors,
    /// Give up after this much simulated time, s.
    #[arg(long, default_value_t = 600.0)]
    time_limit: f64,
    /// End the run stalled after this much simulated time without progress toward the
    /// target, ms (0: never).
    #[arg(long, default_value_t = waylink_firmware::robot::DEFAULT_STALL_TIMEOUT_MS)]
    stall_timeout: u32,
    /// Run every stepper tick as a board does instead of only the ticks with a step: the
    /// same result, more slowly (the reference loop, for comparison).
    #[arg(long)]
    tick_by_tick: bool,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    if let Err(error) = logging::init(cli.log_format) {
        eprintln!("error: {error}");
        return ExitCode::FAILURE;
    }
    let result = match cli.command {
        Commands::Serve(args) => serve(args),
        Commands::Sim(args) => sim(args),
        Commands::Tune(args) => tune(args),
        Commands::Calibrate(args) => calibrate(args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(error) => {
            eprintln!("error: {error:#}");
            ExitCode::FAILURE
        }
    }
}

fn serve(args: ServeArgs) -> Result<()> {
    let (firmware, link) = args.options.boot()?;
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()?;
    runtime.block_on(async move {
        let shutdown = shutdown_signal().context("cannot listen for signals")?;
        let (stop_tx, stop_rx) = watch::channel(false);
        let boot_id = firmware.boot_id();
        let (robot, task) = spawn_robot(firmware, link, stop_rx);
        if args.pty {
            let pty = transport::PtyMaster::open().context("cannot create a pseudo-terminal")?;
            let mut stdout = std::io::stdout().lock();
            writeln!(stdout, "pty: {}", pty.path())?;
            stdout.flush()?;
            robot.connect(pty).await;
        } else if let Some(path) = &args.serial {
            let port = transport::open_serial(path, args.options.baud)
                .with_context(|| format!("cannot open {path}"))?;
            robot.connect(port).await;
        } else if let Some(addr) = args.tcp {
            let listener = tokio::net::TcpListener::bind(addr)
                .await
                .with_context(|| format!("cannot listen on {addr}"))?;
            tracing::info!(addr = %listener.local_addr()?, "listening");
            tokio::spawn(transport::serve_tcp(listener, robot.clone()));
        } else {
            bail!("choose --pty, --serial PATH or --tcp ADDR");
        }
        tracing::info!(
            boot_id = format!("{boot_id:08x}"),
            speed = args.options.speed,
            "robot running"
        );
        shutdown.await;
        stop_tx.send_replace(true);
        let firmware = task.await?;
        let report = robot.report();
        tracing::info!(
            ?report,
            telemetry_dropped = firmware.telemetry_dropped(),
            "stopped"
        );
        Ok(())
    })
}

fn calibrate(args: CalibrateArgs) -> Result<()> {
    let params = apply_params(RobotParams::default(), &args.params)?;
    let config = CalibrateConfig {
        params,
        truth: args
            .odometry
            .true_geometry(&params)
            .unwrap_or(Geometry::of(&params)),
        side_mm: args.side,
        runs: args.runs,
        measurement_noise_mm: args.measurement_noise_mm,
        slip: [args.slip_right, args.slip_left],
        seed: args.seed,
    };
    let report = waylink_robot::calibrate::calibrate(&config)?;
    if args.json {
        let keys = serde_json::json!({
            "e_d": report.e_d,
            "e_b": report.e_b,
            "true_e_d": report.true_e_d,
            "true_e_b": report.true_e_b,
            "e_max_syst_before_mm": report.e_max_syst_before_mm,
            "e_max_syst_after_mm": report.e_max_syst_after_mm,
            "rectangle_cross_track_before_mm": report.rectangle_cross_track_before_mm,
            "rectangle_cross_track_after_mm": report.rectangle_cross_track_after_mm,
            "corrected": report.before.corrected,
        });
        println!("{keys}");
    } else {
        let c = report.before.corrected;
        println!(
            "UMBmark, {} runs each way around a {} mm square",
            args.runs, args.side
        );
        println!("E_d {:.6} (true {:.6})", report.e_d, report.true_e_d);
        println!("E_b {:.6} (true {:.6})", report.e_b, report.true_e_b);
        println!(
            "corrected: right wheel {:.4} mm, left wheel {:.4} mm, track width {:.4} mm",
            c.right_wheel_diameter_mm, c.left_wheel_diameter_mm, c.track_width_mm
        );
        println!(
            "E_max,syst {:.2} mm before, {:.2} mm after",
            report.e_max_syst_before_mm, report.e_max_syst_after_mm
        );
        println!(
            "rectangle, average cross-track error on the true pose: {:.3} mm before, {:.3} mm after",
            report.rectangle_cross_track_before_mm, report.rectangle_cross_track_after_mm
        );
    }
    Ok(())
}

fn sim(args: SimArgs) -> Result<()> {
    let path = paths::load(&args.path)?;
    let params = apply_params(RobotParams::default(), &args.params)?;
    for (name, slip) in [
        ("slip-right", args.slip_right),
        ("slip-left", args.slip_left),
    ] {
        if !(0.0..1.0).contains(&slip) {
            bail!("--{name} {slip} is not a fraction in [0, 1)");
        }
    }
    if !(args.time_limit > 0.0 && args.time_limit.is_finite()) {
        bail!(
            "--time-limit {} is not a positive number of seconds",
            args.time_limit
        );
    }
    let config = SimConfig {
        params,
        start: args.start.unwrap_or_else(|| path_start(&path)),
        time_limit_s: args.time_limit,
        realism: Realism {
            slip_right: args.slip_right,
            slip_left: args.slip_left,
            start_error: args.start_error.unwrap_or_default(),
            seed: args.seed,
            wheels: args.odometry.true_geometry(&params),
        },
        record_every: u32::from(args.trajectory.is_some() || args.plot.is_some()),
        stall_timeout_ms: args.stall_timeout,
        tick_by_tick: args.tick_by_tick,
        objectives_only: false,
    };
    let started = Instant::now();
    let mut result = simulate(&path, &config);
    let mut ticks_per_second = None;
    if let Some(n) = args.repeat {
        let quiet = SimConfig {
            record_every: 0,
            ..config.clone()
        };
        let started = Instant::now();
        let ticks: u64 = (0..n).map(|_| simulate(&path, &quiet).ticks).sum();
        ticks_per_second = Some(ticks as f64 / started.elapsed().as_secs_f64());
    }
    let elapsed = started.elapsed();
    if let Some(out) = &args.trajectory {
        write_trajectory(out, &result)
            .with_context(|| format!("cannot write {}", out.display()))?;
    }
    if let Some(out) = &args.plot {
        let svg = plot::run_svg(&args.path, &path, &result.trajectory, &params)?;
        std::fs::write(out, svg).with_context(|| format!("cannot write {}", out.display()))?;
    }
    result.trajectory.clear();
    if args.json {
        let mut value = serde_json::to_value(&result)?;
        if let Some(rate) = ticks_per_second {
            value["ticks_per_second"] = rate.into();
        }
        println!("{value}");
    } else {
        print_summary(
            &args.path,
            path.len() - 1,
            &result,
            ticks_per_second,
            elapsed.as_secs_f64(),
        );
    }
    Ok(())
}

fn print_summary(
    name: &str,
    targets: usize,
    r: &SimResult,
    ticks_per_second: Option<f64>,
    wall_s: f64,
) {
    let m = &r.metrics;
    println!(
        "path {name}: {} of {targets} waypoints reached{}",
        r.waypoints_reached,
        match (r.reached_all_waypoints, &r.stalled) {
            (true, _) => " (complete)".to_string(),
            (false, Some(stall)) => format!(
                " (stalled: no progress toward waypoint {} for {:.1} s, {:.0} mm from it)",
                stall.target,
                stall.stalled_ms as f64 / 1000.0,
                stall.distance
            ),
            (false, None) => " (time limit)".to_string(),
        }
    );
    println!(
        "  average cross-track error      {:8.3} mm   (max {:.2} mm)",
        m.avg_cross_track_error_mm, m.max_cross_track_error_mm
    );
    println!(
        "  average distance to the path   {:8.3} mm",
        m.avg_path_distance_mm
    );
    println!(
        "  average velocity error         {:8.3} mm/s (commanded)",
        m.avg_velocity_error_mm_s
    );
    println!(
        "  measured from steps, 5 ms      {:8.3} mm/s",
        m.avg_measured_velocity_error_mm_s
    );
    println!(
        "  measured from steps, 100 ms    {:8.3} mm/s",
        r.avg_measured_velocity_error_100ms_mm_s
    );
    println!(
        "  duration {:.2} s, driven {:.1} mm (reference {:.1} mm), {} ticks in {:.1} ms",
        r.duration_s,
        r.path_length_mm,
        r.reference_length_mm,
        r.ticks,
        wall_s * 1000.0
    );
    if let Some(rate) = ticks_per_second {
        println!("  {:.1} million ticks per second", rate / 1e6);
    }
}

fn write_trajectory(out: &PathBuf, result: &SimResult) -> std::io::Result<()> {
    let mut file = std::io::BufWriter::new(std::fs::File::create(out)?);
    writeln!(
        file,
        "t,x,y,theta,true_x,true_y,true_theta,v_cmd,omega_cmd,v_meas,v_meas_100ms,target"
    )?;
    for s in &result.trajectory {
        writeln!(
            file,
            "{:.3},{:.3},{:.3},{:.5},{:.3},{:.3},{:.5},{:.3},{:.4},{:.3},{:.3},{}",
            s.t,
            s.pose.x,
            s.pose.y,
            s.pose.theta,
            s.true_pose.x,
            s.true_pose.y,
            s.true_pose.theta,
            s.v_cmd,
            s.omega_cmd,
            s.v_meas,
            s.v_meas_100ms,
            s.target
        )?;
    }
    file.flush()
}

fn tune(args: TuneArgs) -> Result<()> {
    use waylink_robot::mopso::{Settings, knee, optimise};
    use waylink_robot::tune::{Tuning, VARIABLES, feasible, params_body};
    let path = paths::load(&args.path)?;
    let settings = Settings {
        particles: args.particles as usize,
        evaluations: args.evaluations as usize,
        seed: args.seed,
        ..Settings::default()
    };
    let config = SimConfig {
        start: path_start(&path),
        ..SimConfig::default()
    };
    let tuning = Tuning::new(path, config);
    let bar = indicatif::ProgressBar::new(args.evaluations);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{bar:40} {pos}/{len} evaluations, {per_sec}, {elapsed_precise} {msg}",
        )
        .expect("progress template"),
    );
    let started = Instant::now();
    let archive = optimise(&tuning, &settings, &|done, size| {
        bar.set_position(done as u64);
        bar.set_message(format!("archive {size}"));
    });
    bar.finish_and_clear();
    let elapsed = started.elapsed().as_secs_f64();
    let front = feasible(archive.front());
    let Some(best) = knee(&front) else {
        bail!(
            "no run of {} reached every waypoint: try more evaluations",
            args.path
        );
    };
    eprintln!(
        "{} evaluations in {elapsed:.2} s ({:.0} per second, {} threads); {} solutions on the front",
        args.evaluations,
        args.evaluations as f64 / elapsed,
        rayon::current_num_threads(),
        front.len()
    );
    if let Some(out) = &args.plot {
        let svg = plot::front_svg(&args.path, &front, Some(best))?;
        std::fs::write(out, svg).with_context(|| format!("cannot write {}", out.display()))?;
    }
    if args.apply {
        println!("{}", params_body(best));
    } else if args.json {
        let rows: Vec<_> = front
            .iter()
            .map(|s| {
                let mut row = params_body(s);
                row["avg_cross_track_error_mm"] = s.f[0].into();
                row["avg_velocity_error_mm_s"] = s.f[1].into();
                row["knee"] = (std::ptr::eq(s, best)).into();
                row
            })
            .collect();
        println!(
            "{}",
            serde_json::json!({ "path": args.path, "evaluations": args.evaluations, "seconds": elapsed, "front": rows })
        );
    } else {
        println!(
            "{},avg_cross_track_error_mm,avg_velocity_error_mm_s,knee",
            VARIABLES.join(",")
        );
        for s in &front {
            let x: Vec<String> = s.x.iter().map(|v| format!("{v:.4}")).collect();
            println!(
                "{},{:.4},{:.4},{}",
                x.join(","),
                s.f[0],
                s.f[1],
                std::ptr::eq(s, best)
            );
        }
    }
    Ok(())
}

//! CPU time per three-camera timestep (user + system, from /proc/self/stat), which the
//! machine's load does not inflate as much as wall time: on 2 free cores the wall time
//! is at least half of it. `timestep_cpu [width] [steps]` on ray-cast frames.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs, clippy::print_stdout)]

use pipeline::synthetic::{SyntheticSpear, render};
use pipeline::{Calibration, Pipeline, PipelineConfig};

fn cpu_ms() -> f64 {
    let s = std::fs::read_to_string("/proc/self/stat").unwrap();
    // Fields after the command name in parentheses: utime is field 14, stime 15 (1-based).
    let rest = &s[s.rfind(')').unwrap() + 2..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks: f64 = f[11].parse::<f64>().unwrap() + f[12].parse::<f64>().unwrap();
    ticks * 10.0 // USER_HZ = 100
}

fn main() {
    let a: Vec<String> = std::env::args().collect();
    let width: u32 = a.get(1).and_then(|s| s.parse().ok()).unwrap_or(2048);
    let steps: u32 = a.get(2).and_then(|s| s.parse().ok()).unwrap_or(100);
    let calib = Calibration::nominal(width, width * 3 / 4).unwrap();
    let sp: Vec<SyntheticSpear> = (0..12u32)
        .map(|i| {
            let f = f64::from(i);
            SyntheticSpear {
                base_m: [0.3 + 0.07 * f, -0.35 + ((f * 0.37) % 0.7)],
                height_m: 0.08 + (f * 0.023) % 0.25,
                diameter_m: 0.012,
                taper: 0.75,
            }
        })
        .collect();
    let fa: Vec<_> = calib.cameras.iter().map(|c| render(c, 0.0, &sp)).collect();
    let fb: Vec<_> = calib.cameras.iter().map(|c| render(c, 1.0 / 30.0, &sp)).collect();
    let mut p = Pipeline::new(&calib, PipelineConfig::default()).unwrap();
    let (ra, rb): (Vec<_>, Vec<_>) = (fa.iter().collect(), fb.iter().collect());
    for k in 0..5u32 {
        p.step(if k % 2 == 0 { &ra } else { &rb }, f64::from(k) / 30.0).unwrap();
    }
    let (c0, t0) = (cpu_ms(), std::time::Instant::now());
    let mut walls = Vec::new();
    for k in 5..5 + steps {
        let out = p.step(if k % 2 == 0 { &ra } else { &rb }, f64::from(k) / 30.0).unwrap();
        walls.push(out.timings.total_ms);
    }
    let cpu = (cpu_ms() - c0) / f64::from(steps);
    walls.sort_by(f64::total_cmp);
    println!(
        "{width}x{}: {cpu:.1} CPU-ms per timestep (so >= {:.1} ms wall on 2 free cores); wall median {:.1} ms, min {:.1} ms over {steps} steps ({:.1} s)",
        width * 3 / 4,
        cpu / 2.0,
        walls[walls.len() / 2],
        walls[0],
        t0.elapsed().as_secs_f64()
    );
}

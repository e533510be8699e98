//! Learn a known successor matrix with the structured filter and compare with the dense one.
//!
//! `cargo run --release -p makrl-kalman --example sr_filter`

use std::time::Instant;

use faer::Mat;
use makrl_kalman::{CovarianceForm, DenseSrReference, MatrixNormal, ProcessNoise};
use rand::{RngExt, SeedableRng};

fn main() -> Result<(), makrl_kalman::KalmanError> {
    let l = 12;
    let mut rng = rand_pcg::Pcg64::seed_from_u64(7);
    let truth = Mat::from_fn(l, l, |i, j| if i == j { 1.0 } else { rng.random_range(-0.2..0.2) });
    let mut structured = MatrixNormal::isotropic(l, 0.0, 10.0);
    let mut dense =
        DenseSrReference::new(&Mat::zeros(l, l), &Mat::from_fn(l, l, |i, j| if i == j { 10.0 } else { 0.0 }))?;
    let noise = 0.05_f64;
    let (mut t_structured, mut t_dense) = (0.0, 0.0);
    for step in 1..=200 {
        let g: Vec<f64> = (0..l).map(|_| rng.random_range(-1.0..1.0)).collect();
        let phi: Vec<f64> = (0..l)
            .map(|p| (0..l).map(|i| truth[(p, i)] * g[i]).sum::<f64>() + noise.sqrt() * rng.random_range(-1.7..1.7))
            .collect();
        let t = Instant::now();
        structured.predict(1.0, &ProcessNoise::Isotropic(1e-6))?;
        structured.update(&g, &phi, noise, CovarianceForm::Joseph)?;
        t_structured += t.elapsed().as_secs_f64();
        let t = Instant::now();
        dense.predict(1.0, &Mat::from_fn(l, l, |i, j| if i == j { 1e-6 } else { 0.0 }))?;
        dense.update(&g, &phi, noise, CovarianceForm::Joseph)?;
        t_dense += t.elapsed().as_secs_f64();
        if step % 50 == 0 {
            let err = (0..l * l)
                .map(|c| (structured.mean()[(c % l, c / l)] - truth[(c % l, c / l)]).powi(2))
                .sum::<f64>()
                .sqrt();
            let gap = (0..l * l)
                .map(|c| (structured.mean()[(c % l, c / l)] - dense.mean_matrix()[(c % l, c / l)]).abs())
                .fold(0.0, f64::max);
            println!("step {step:3}: ‖M − M_true‖_F = {err:.4}, max |structured − dense| = {gap:.1e}");
        }
    }
    println!(
        "L = {l}: structured {:.2} µs/step, dense {:.2} ms/step ({:.0}× faster), state {} bytes vs {} bytes",
        t_structured / 200.0 * 1e6,
        t_dense / 200.0 * 1e3,
        t_dense / t_structured,
        structured.memory_bytes(),
        (l * l) * (l * l) * 8
    );
    Ok(())
}

//! DDPM/DDIM against diffusers v0.11.1.
//!
//! Reference values were produced by diffusers 0.11.1 (`DDPMScheduler` / `DDIMScheduler` with
//! `num_train_timesteps=100, beta_schedule="squaredcos_cap_v2", clip_sample=True,
//! prediction_type="epsilon", variance_type="fixed_small", set_alpha_to_one=True,
//! steps_offset=0`) under PyTorch 2.15 CPU, float32; the DDPM variance noise was fixed to the `Z`
//! tensor below by replacing `torch.randn`.

use candle_core::{Device, Tensor};
use olx_policy::scheduler::{Ddim, Ddpm, NoiseSchedule, SchedulerConfig};

const SAMPLE: [f32; 6] = [0.3, -0.7, 1.2, 0.05, -1.5, 0.9];
const EPS: [f32; 6] = [0.1, 0.4, -0.6, 0.2, 0.8, -1.1];
const Z: [f32; 6] = [0.5, -0.25, 1.0, 0.75, -0.3, 0.2];

fn schedule() -> NoiseSchedule {
    NoiseSchedule::new(SchedulerConfig::default()).unwrap()
}

fn t(v: &[f32]) -> Tensor {
    Tensor::from_slice(v, (1, 3, 2), &Device::Cpu).unwrap()
}

fn assert_close(got: &[f32], want: &[f64], tol: f64, what: &str) {
    assert_eq!(got.len(), want.len(), "{what}: length");
    for (i, (g, w)) in got.iter().zip(want).enumerate() {
        assert!(
            ((*g as f64) - w).abs() <= tol,
            "{what}[{i}]: got {g}, diffusers {w}"
        );
    }
}

fn vals(x: &Tensor) -> Vec<f32> {
    x.flatten_all().unwrap().to_vec1().unwrap()
}

#[test]
fn betas_and_alphas_cumprod_match_diffusers() {
    let s = schedule();
    let betas: [(usize, f64); 11] = [
        (0, 0.00063128158217296),
        (1, 0.0011169370263814926),
        (2, 0.0016028991667553782),
        (10, 0.005530369933694601),
        (25, 0.013449138961732388),
        (50, 0.03154633939266205),
        (75, 0.07470115274190903),
        (90, 0.1887514442205429),
        (97, 0.5553756356239319),
        (98, 0.7499392628669739),
        (99, 0.9990000128746033),
    ];
    let ac: [(usize, f64); 11] = [
        (0, 0.9993687272071838),
        (1, 0.9982525110244751),
        (2, 0.9966524243354797),
        (10, 0.9667166471481323),
        (25, 0.8356205224990845),
        (50, 0.47826457023620605),
        (75, 0.1334948092699051),
        (90, 0.01954437419772148),
        (97, 0.0009711928432807326),
        (98, 0.00024285720428451896),
        (99, 2.4285407107527135e-07),
    ];
    assert_eq!(s.betas().len(), 100);
    for (i, b) in betas {
        assert!(
            (s.betas()[i] as f64 - b).abs() < 1e-7,
            "beta[{i}] = {} vs {b}",
            s.betas()[i]
        );
    }
    for (i, a) in ac {
        assert!(
            (s.alphas_cumprod()[i] as f64 - a).abs() < 1e-7,
            "alphas_cumprod[{i}] = {} vs {a}",
            s.alphas_cumprod()[i]
        );
    }
}

#[test]
fn ddim_timesteps_are_leading_spacing() {
    let d = Ddim::new(schedule(), 10).unwrap();
    assert_eq!(d.timesteps(), &[90, 80, 70, 60, 50, 40, 30, 20, 10, 0]);
    let ddpm = Ddpm::new(schedule());
    let ts = ddpm.timesteps();
    assert_eq!(ts.len(), 100);
    assert_eq!(&ts[..3], &[99, 98, 97]);
    assert_eq!(&ts[98..], &[1, 0]);
    assert!(Ddim::new(schedule(), 0).is_err());
    assert!(Ddim::new(schedule(), 101).is_err());
}

#[test]
fn ddim_steps_match_diffusers() {
    let d = Ddim::new(schedule(), 10).unwrap();
    let want: [(usize, [f64; 6]); 4] = [
        (
            90,
            [
                0.38744619488716125,
                0.09079375863075256,
                -0.2820897400379181,
                -0.10050222277641296,
                0.4733857214450836,
                -0.7603297233581543,
            ],
        ),
        (
            50,
            [
                0.3225567638874054,
                -0.5528265833854675,
                0.4315856099128723,
                0.012608155608177185,
                -0.3103446364402771,
                0.12848317623138428,
            ],
        ),
        (
            10,
            [
                0.2889876067638397,
                -0.7758705615997314,
                0.9846091866493225,
                0.018763883039355278,
                -0.9795841574668884,
                0.9720466136932373,
            ],
        ),
        (
            0,
            [
                0.2975814640522003,
                -0.7102742791175842,
                1.0,
                0.04498917609453201,
                -1.0,
                0.9279305934906006,
            ],
        ),
    ];
    for (step, w) in want {
        let out = d.step(&t(&EPS), step, &t(&SAMPLE)).unwrap();
        assert_close(&vals(&out), &w, 1e-6, &format!("DDIM step t={step}"));
    }
}

#[test]
fn ddpm_steps_match_diffusers() {
    let d = Ddpm::new(schedule());
    let want: [(usize, [f64; 6]); 4] = [
        (
            99,
            [
                0.5247421264648438,
                -0.287543386220932,
                1.052884817123413,
                0.7355464696884155,
                -0.3628042936325073,
                0.2438974529504776,
            ],
        ),
        (
            50,
            [
                0.38787949085235596,
                -0.7545266151428223,
                1.3630900382995605,
                0.17313764989376068,
                -1.5270459651947021,
                0.9367226362228394,
            ],
        ),
        (
            1,
            [
                0.3075404763221741,
                -0.7161129117012024,
                1.0923047065734863,
                0.059746868908405304,
                -1.1865569353103638,
                0.9339359402656555,
            ],
        ),
        // t = 0: no noise; diffusers' coefficient β_0/(1 − ᾱ_0) is 1.0000139 in float32.
        (
            0,
            [
                0.2975856065750122,
                -0.7102841734886169,
                1.0000139474868774,
                0.044989801943302155,
                -1.0000139474868774,
                0.9279435276985168,
            ],
        ),
    ];
    for (step, w) in want {
        let out = d.step(&t(&EPS), step, &t(&SAMPLE), Some(&t(&Z))).unwrap();
        assert_close(&vals(&out), &w, 1e-6, &format!("DDPM step t={step}"));
    }
    let var: [(usize, f64); 3] = [
        (99, 0.9987576603889465),
        (50, 0.030604366213083267),
        (1, 0.00040348866605199873),
    ];
    for (step, v) in var {
        let got = d.variance(step).unwrap() as f64;
        assert!(
            (got - v).abs() < 1e-7 * v.max(1.0),
            "variance t={step}: {got} vs {v}"
        );
    }
    assert!((d.variance(0).unwrap() as f64 - 1e-20).abs() < 1e-26);
    assert!(
        d.step(&t(&EPS), 50, &t(&SAMPLE), None).is_err(),
        "t > 0 needs noise"
    );
}

#[test]
fn add_noise_matches_diffusers() {
    let s = schedule();
    let want: [(usize, [f64; 6]); 3] = [
        (
            0,
            [
                0.3024178147315979,
                -0.6897289156913757,
                1.1845461130142212,
                0.05500924214720726,
                -1.4794262647628784,
                0.8720781803131104,
            ],
        ),
        (
            37,
            [
                0.303669273853302,
                -0.3485959768295288,
                0.6463103294372559,
                0.15481211245059967,
                -0.7794694900512695,
                0.11529433727264404,
            ],
        ),
        (
            99,
            [
                0.10014782845973969,
                0.39965498447418213,
                -0.5994086265563965,
                0.20002461969852448,
                0.799260675907135,
                -1.09955632686615,
            ],
        ),
    ];
    // One batch of three samples with different timesteps.
    let x0 = Tensor::cat(&[t(&SAMPLE), t(&SAMPLE), t(&SAMPLE)], 0).unwrap();
    let e = Tensor::cat(&[t(&EPS), t(&EPS), t(&EPS)], 0).unwrap();
    let out = s.add_noise(&x0, &e, &[0, 37, 99]).unwrap();
    for (i, (step, w)) in want.iter().enumerate() {
        assert_close(
            &vals(&out.get(i).unwrap()),
            w,
            1e-6,
            &format!("add_noise t={step}"),
        );
    }
    assert!(
        s.add_noise(&x0, &e, &[0, 100, 1]).is_err(),
        "timestep 100 out of range"
    );
    assert!(
        s.add_noise(&x0, &e, &[0, 1]).is_err(),
        "batch/timestep count mismatch"
    );
}

#[test]
fn ddim_sample_is_within_clip_range() {
    let d = Ddim::new(schedule(), 10).unwrap();
    let noise = Tensor::from_slice(
        &[3.0f32, -2.5, 0.1, 4.0, -0.2, 1.7],
        (1, 3, 2),
        &Device::Cpu,
    )
    .unwrap();
    // A denoiser that predicts a constant ε: the output is still clipped x̂_0 at the end.
    let out = d
        .sample(&noise, |x, ts| {
            assert_eq!(ts.dims(), &[1]);
            Ok((x.ones_like()? * 0.3)?)
        })
        .unwrap();
    for v in vals(&out) {
        assert!((-1.0..=1.0).contains(&v), "{v} outside [-1, 1]");
    }
}

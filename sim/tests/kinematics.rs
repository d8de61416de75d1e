//! Rapier forward kinematics against an independent modified-DH implementation (Franka's
//! published parameters, Craig convention), computed in f64.

use mirl_sim::robot::{BASE_POSITION, PandaModel};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

type M4 = [[f64; 4]; 4];

fn mul(a: &M4, b: &M4) -> M4 {
    let mut c = [[0.0; 4]; 4];
    for i in 0..4 {
        for j in 0..4 {
            c[i][j] = (0..4).map(|k| a[i][k] * b[k][j]).sum();
        }
    }
    c
}

/// Modified DH link transform: RotX(alpha) TransX(a) RotZ(theta) TransZ(d).
fn mdh(a: f64, d: f64, alpha: f64, theta: f64) -> M4 {
    let (sa, ca) = alpha.sin_cos();
    let (st, ct) = theta.sin_cos();
    [
        [ct, -st, 0.0, a],
        [st * ca, ct * ca, -sa, -d * sa],
        [st * sa, ct * sa, ca, d * ca],
        [0.0, 0.0, 0.0, 1.0],
    ]
}

/// Hand frame by modified DH: base, 7 joints, flange (d = 0.107), hand (-pi/4 about z).
fn dh_hand(q: &[f64; 7]) -> M4 {
    use std::f64::consts::FRAC_PI_2 as H;
    let rows = [
        (0.0, 0.333, 0.0),
        (0.0, 0.0, -H),
        (0.0, 0.316, H),
        (0.0825, 0.0, H),
        (-0.0825, 0.384, -H),
        (0.0, 0.0, H),
        (0.088, 0.0, H),
    ];
    let mut t: M4 = [
        [1.0, 0.0, 0.0, BASE_POSITION[0]],
        [0.0, 1.0, 0.0, BASE_POSITION[1]],
        [0.0, 0.0, 1.0, BASE_POSITION[2]],
        [0.0, 0.0, 0.0, 1.0],
    ];
    for (i, (a, d, alpha)) in rows.iter().enumerate() {
        t = mul(&t, &mdh(*a, *d, *alpha, q[i]));
    }
    t = mul(&t, &mdh(0.0, 0.107, 0.0, 0.0));
    mul(&t, &mdh(0.0, 0.0, 0.0, -std::f64::consts::FRAC_PI_4))
}

#[test]
fn rapier_fk_matches_modified_dh() {
    let model = PandaModel::new().unwrap();
    let limits = *model.limits();
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let (mut worst_pos, mut worst_rot) = (0.0f64, 0.0f64);
    for _ in 0..5000 {
        let q: [f64; 7] =
            std::array::from_fn(|i| rng.random_range(limits.lower[i]..=limits.upper[i]));
        let qd = q;
        let t = dh_hand(&qd);
        let hand = model.hand_pose(&q);
        // Frame origin.
        for (j, row) in t.iter().take(3).enumerate() {
            worst_pos = worst_pos.max((hand.frame_origin[j] as f64 - row[3]).abs());
        }
        // End-effector point: 0.04 m along the hand's z axis.
        for (j, row) in t.iter().take(3).enumerate() {
            let expect = row[3] + 0.04 * row[2];
            worst_pos = worst_pos.max((hand.eef[j] as f64 - expect).abs());
        }
        // Rotation: angle of E = R_dh^T R_rapier, from its skew part (precise for small angles).
        let r = hand.rotation;
        let e = |a: usize, b: usize| (0..3).map(|k| t[k][a] * r.col(b)[k] as f64).sum::<f64>();
        let trace = e(0, 0) + e(1, 1) + e(2, 2);
        assert!(trace > 0.0, "rotation differs by more than 90 degrees");
        let axis = [e(2, 1) - e(1, 2), e(0, 2) - e(2, 0), e(1, 0) - e(0, 1)];
        let angle = (0.5 * axis.iter().map(|v| v * v).sum::<f64>().sqrt()).asin();
        worst_rot = worst_rot.max(angle);
    }
    println!("worst position error {worst_pos:e} m, worst rotation error {worst_rot:e} rad");
    assert!(worst_pos <= 1e-6, "position error {worst_pos:e} m");
    assert!(worst_rot <= 1e-6, "rotation error {worst_rot:e} rad");
}

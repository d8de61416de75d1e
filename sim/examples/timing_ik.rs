use mirl_sim::ik::*;
use mirl_sim::robot::PandaModel;
use mirl_sim::scene::{ObjectConfig, Scene};
use rand::{Rng, SeedableRng};
use rapier3d::math::{Jacobian, Vector};
fn main() {
    let model = PandaModel::new().unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    let q = [0.1, -0.5, 0.2, -2.0, 0.1, 1.5, 0.3];
    let t0 = std::time::Instant::now();
    let mut acc = 0.0;
    let mut jac = Jacobian::zeros(7);
    for _ in 0..100000 { acc += model.hand_pose_and_jacobian(&q, &mut jac).eef.x; }
    println!("fk+jac {:?}", t0.elapsed() / 100000);
    let t0 = std::time::Instant::now();
    for _ in 0..100000 { acc += model.hand_pose(&q).eef.x; }
    println!("fk {:?}", t0.elapsed() / 100000);
    let scene = Scene::new(ObjectConfig::default());
    let t0 = std::time::Instant::now();
    for _ in 0..10000 { acc += scene.arm_penetration(&model, &q).table as u8 as f64; }
    println!("penetration {:?}", t0.elapsed() / 10000);
    let t0 = std::time::Instant::now();
    for _ in 0..10000 { acc += model.link_poses(&q)[3].translation.x; }
    println!("link_poses {:?}", t0.elapsed() / 10000);
    let mut solver = IkSolver::new(&model, IkOptions::default());
    let (mut ok, mut fail) = (std::time::Duration::ZERO, std::time::Duration::ZERO);
    let (mut nok, mut nfail) = (0, 0);
    for _ in 0..1000 {
        let p = Vector::new(rng.random_range(-1.1..-0.1), rng.random_range(-0.5..0.5), rng.random_range(0.725..1.675));
        let t = IkTarget { position: p, orientation: random_orientation(&mut rng) };
        let t0 = std::time::Instant::now();
        let r = solver.solve(&t, &mut rng);
        let hz = t.orientation * Vector::Z;
        let p7 = p - hz * 0.147;
        let far = (p7 - Vector::new(0.0, 0.0, 1.008)).length() > 0.8075;
        if far { FAR.with(|f| *f.borrow_mut() += if r.is_some() {1000} else {1}); }
        if let Some(s) = &r { ATT.with(|a| a.borrow_mut()[s.attempts] += 1); }
        if r.is_some() { ok += t0.elapsed(); nok += 1 } else { fail += t0.elapsed(); nfail += 1 }
    }
    FAR.with(|f| println!("far {}", f.borrow()));
    ATT.with(|a| println!("attempts {:?}", a.borrow()));
    println!("ik ok {} avg {:?}; fail {} avg {:?} {acc}", nok, ok / nok, nfail, fail / nfail.max(1));
}
#[allow(dead_code)]
fn unused() {}

thread_local! { static FAR: std::cell::RefCell<u32> = std::cell::RefCell::new(0); static ATT: std::cell::RefCell<[u32;10]> = std::cell::RefCell::new([0;10]); }

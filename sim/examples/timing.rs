use mirl_sim::robot::PandaModel;
use mirl_sim::scene::{ObjectRanges, Scene};
use mirl_sim::trajectory::*;
use rand::SeedableRng;
fn main() {
    let model = PandaModel::new().unwrap();
    let profiles = DeformationProfiles::new();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    let mut total = GenerationStats::default();
    let t0 = std::time::Instant::now();
    for c in 0..4 {
        let scene = Scene::new(ObjectRanges::default().sample(&mut rng));
        let mut g = PairGenerator::new(&model, &scene, GeneratorConfig::default(), &profiles);
        for _ in 0..10 { let (_, s) = g.generate(5, &mut rng).unwrap(); total.merge(&s); }
        let _ = c;
    }
    let dt = t0.elapsed();
    println!("{:?} per trajectory {:?}", dt, dt / total.trajectories as u32);
    println!("{:#?} ik rate {}", total, total.ik_success_rate());
}

//! `n`-step returns against a brute-force computation over whole episodes:
//! every stored transition's return, bootstrap weight and next state, for
//! random episodes that terminate, are truncated, or stop short, and the
//! one-step case identical to a plain push.

use neuroretract::agent::{NStepReturns, ReplayBuffer};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

#[test]
fn n_step_returns_match_a_brute_force_sum_over_the_episode() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let mut checked = 0;
    for case in 0..300 {
        let n = rng.random_range(1..12usize);
        let gamma = rng.random_range(0.5..0.9999);
        let len = rng.random_range(1..40usize);
        let terminated = rng.random::<bool>();
        let d = 2;
        // States s_0..s_len, each [t, case]; rewards r_0..r_(len-1).
        let state = |t: usize| vec![t as f64, case as f64];
        let rewards: Vec<f64> = (0..len).map(|_| rng.random_range(-2.0..1.0)).collect();
        let mut replay = ReplayBuffer::new(1000, d);
        let mut ns = NStepReturns::new(n, gamma);
        for (t, &r) in rewards.iter().enumerate() {
            let last = t + 1 == len;
            ns.push(
                &mut replay,
                &state(t),
                &[t as f64 / 100.0],
                r,
                &state(t + 1),
                last && terminated,
            );
        }
        ns.flush(&mut replay, &state(len), terminated);
        let [obs, act, reward, next_obs, boot] = replay.parts();
        assert_eq!(act.len(), len, "case {case}: every transition stored once");
        for (k, &a) in act.iter().enumerate() {
            let t = (a * 100.0).round() as usize;
            assert_eq!(obs[k * d], t as f64);
            let end = (t + n).min(len);
            let want: f64 = (t..end)
                .map(|i| gamma.powi((i - t) as i32) * rewards[i])
                .sum();
            assert!(
                (reward[k] - want).abs() < 1e-12,
                "case {case}: t {t}, return {} against {want}",
                reward[k]
            );
            assert_eq!(
                next_obs[k * d],
                end as f64,
                "case {case}: t {t}: next state"
            );
            let m = end - t;
            let want_boot = if terminated && end == len {
                0.0
            } else {
                gamma.powi(m as i32 - 1)
            };
            assert!(
                (boot[k] - want_boot).abs() < 1e-12,
                "case {case}: t {t}: bootstrap {} against {want_boot}",
                boot[k]
            );
            checked += 1;
        }
    }
    assert!(checked > 3000, "{checked} transitions checked");
}

#[test]
fn one_step_returns_are_plain_transitions() {
    let mut a = ReplayBuffer::new(64, 1);
    let mut b = ReplayBuffer::new(64, 1);
    let mut ns = NStepReturns::new(1, 0.99);
    for t in 0..50 {
        let term = t == 49;
        let (s, s1, r) = ([t as f64], [t as f64 + 1.0], (t as f64).sin());
        a.push(&s, &[0.5], r, &s1, term);
        ns.push(&mut b, &s, &[0.5], r, &s1, term);
    }
    ns.flush(&mut b, &[50.0], true);
    assert_eq!(a.parts(), b.parts());
}

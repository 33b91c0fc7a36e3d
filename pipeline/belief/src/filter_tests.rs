use ndarray::{Array1, Array2, array};
use unbolt_run::Check;

use super::*;

/// Two image states c0, c1, then s0, s1, s2 and ⊥ (index 5).
const STATES: usize = 6;
const BOTTOM: usize = 5;

fn filter(mode: BeliefMode, trust: f64, bottom: BottomRule, unfamiliar_weight: f64) -> Filter {
    let params = BeliefParams {
        mode,
        trust,
        bottom,
        unfamiliar_weight,
    }
    .checked()
    .unwrap();
    Filter::new(&params, &[0.75, 0.25], STATES, BOTTOM).unwrap()
}

fn filtering(trust: f64) -> Filter {
    filter(BeliefMode::Filter, trust, BottomRule::Stay, 0.5)
}

/// The PSG of an image over every state.
fn psg(c0: f64) -> Array1<f64> {
    array![c0, 1.0 - c0, 0.0, 0.0, 0.0, 0.0]
}

/// A primitive that takes c0 to c1 (0.9) or leaves it (0.1), was never demonstrated
/// from c1 (all to ⊥), and takes s0 to c0.
fn transition() -> Array2<f64> {
    let mut p = Array2::zeros((STATES, STATES));
    p[[0, 0]] = 0.1;
    p[[0, 1]] = 0.9;
    p[[1, BOTTOM]] = 1.0;
    p[[2, 0]] = 1.0;
    for s in 3..STATES {
        p[[s, s]] = 1.0;
    }
    p
}

fn close(a: &Array1<f64>, b: &Array1<f64>) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-12)
}

#[test]
fn with_no_trust_the_posterior_is_the_images_psg() {
    let f = filtering(0.0);
    let predicted = f
        .predict(
            array![1.0, 0.0, 0.0, 0.0, 0.0, 0.0].view(),
            transition().view(),
        )
        .unwrap();
    let u = f.image(predicted, psg(0.3).view(), false);
    assert!(close(&u.posterior, &psg(0.3)), "{}", u.posterior);
}

#[test]
fn the_last_image_mode_plans_from_the_psg_whatever_the_prediction() {
    let f = filter(BeliefMode::LastImage, 0.9, BottomRule::Stay, 0.5);
    let u = f.image(array![0.0, 1.0, 0.0, 0.0, 0.0, 0.0], psg(0.8).view(), false);
    assert!(close(&u.posterior, &psg(0.8)));
    assert!(!f.filters());
    // The observation as it is, bit for bit, even where it does not quite sum to 1.
    let reading = array![0.1, 0.2, 0.3, 0.0, 0.0, 0.0];
    assert_eq!(
        f.image(array![0.0, 1.0, 0.0, 0.0, 0.0, 0.0], reading.view(), false)
            .posterior,
        reading
    );
}

#[test]
fn a_trusted_prediction_outweighs_an_unsure_image_and_a_sure_image_outweighs_it() {
    // From c0 the primitive most likely reached c1; the image leans to c0 (0.6, with
    // c0's prior 0.75: a likelihood ratio of 0.5 for c0 against c1).
    let f = filtering(0.9);
    let from_c0 = array![1.0, 0.0, 0.0, 0.0, 0.0, 0.0];
    let predicted = f.predict(from_c0.view(), transition().view()).unwrap();
    assert!(close(&predicted, &array![0.1, 0.9, 0.0, 0.0, 0.0, 0.0]));
    let u = f.image(predicted.clone(), psg(0.6).view(), false);
    assert!(u.posterior[1] > 0.8, "{}", u.posterior);
    // An image sure of c0 (0.999) wins over the prediction.
    let u = f.image(predicted, psg(0.999).view(), false);
    assert!(u.posterior[0] > 0.9, "{}", u.posterior);
    assert!((u.posterior.sum() - 1.0).abs() < 1e-12);
    assert!((u.likelihood.sum() - 1.0).abs() < 1e-12);
}

#[test]
fn bottom_stays_on_its_state_or_spreads_by_the_prior() {
    let from_c1 = array![0.0, 1.0, 0.0, 0.0, 0.0, 0.0];
    let stay = filter(BeliefMode::Filter, 0.5, BottomRule::Stay, 0.5);
    let predicted = stay.predict(from_c1.view(), transition().view()).unwrap();
    assert!(close(&predicted, &from_c1), "{predicted}");
    let prior = filter(BeliefMode::Filter, 0.5, BottomRule::Prior, 0.5);
    let predicted = prior.predict(from_c1.view(), transition().view()).unwrap();
    assert!(
        close(&predicted, &array![0.75, 0.25, 0.0, 0.0, 0.0, 0.0]),
        "{predicted}"
    );
    // Mass on ⊥ itself stays there.
    let at_bottom = array![0.0, 0.0, 0.0, 0.0, 0.0, 1.0];
    let predicted = prior
        .predict(at_bottom.view(), transition().view())
        .unwrap();
    assert!(close(&predicted, &at_bottom));
}

#[test]
fn an_unfamiliar_image_moves_the_belief_less() {
    let predicted = array![0.1, 0.9, 0.0, 0.0, 0.0, 0.0];
    let image = psg(0.95);
    let familiar = filter(BeliefMode::Filter, 0.9, BottomRule::Stay, 0.5)
        .image(predicted.clone(), image.view(), false)
        .posterior;
    let half = filter(BeliefMode::Filter, 0.9, BottomRule::Stay, 0.5)
        .image(predicted.clone(), image.view(), true)
        .posterior;
    let nothing = filter(BeliefMode::Filter, 0.9, BottomRule::Stay, 0.0)
        .image(predicted, image.view(), true)
        .posterior;
    assert!(
        familiar[0] > half[0] && half[0] > nothing[0],
        "{familiar} {half} {nothing}"
    );
    // Weight 0: the image tells nothing; the posterior is the filter's prior.
    let expected = array![
        0.9 * 0.1 + 0.1 * 0.75,
        0.9 * 0.9 + 0.1 * 0.25,
        0.0,
        0.0,
        0.0,
        0.0
    ];
    assert!(close(&nothing, &expected), "{nothing}");
}

#[test]
fn a_prediction_off_the_clusters_falls_back_to_the_psg_at_full_trust() {
    let f = filtering(1.0);
    let u = f.image(array![0.0, 0.0, 0.0, 1.0, 0.0, 0.0], psg(0.3).view(), false);
    assert!(close(&u.posterior, &psg(0.3)), "{}", u.posterior);
    // Below full trust the prior keeps it defined: the image decides.
    let u = filtering(0.5).image(array![0.0, 0.0, 0.0, 1.0, 0.0, 0.0], psg(0.3).view(), false);
    assert!(close(&u.posterior, &psg(0.3)), "{}", u.posterior);
}

#[test]
fn a_symbol_is_read_exactly() {
    let u = filtering(0.9).symbol(array![0.5, 0.5, 0.0, 0.0, 0.0, 0.0], 3);
    assert!(close(&u.posterior, &array![0.0, 0.0, 0.0, 1.0, 0.0, 0.0]));
    assert_eq!(entropy_bits(u.posterior.view()), 0.0);
}

#[test]
fn entropy_is_in_bits() {
    assert!((entropy_bits(array![0.25, 0.25, 0.25, 0.25].view()) - 2.0).abs() < 1e-12);
    assert!((entropy_bits(array![0.5, 0.5, 0.0].view()) - 1.0).abs() < 1e-12);
    // A certain belief has entropy +0, as the eval table stores it (not -0).
    assert!(entropy_bits(array![0.0, 1.0].view()).is_sign_positive());
}

#[test]
fn a_space_that_does_not_fit_is_an_error() {
    let params = BeliefParams::default().checked().unwrap();
    assert!(Filter::new(&params, &[], STATES, BOTTOM).is_err());
    assert!(Filter::new(&params, &[0.5, 0.5], STATES, 1).is_err());
    assert!(Filter::new(&params, &[0.5, 0.0], STATES, BOTTOM).is_err());
    let f = Filter::new(&params, &[0.5, 0.5], STATES, BOTTOM).unwrap();
    let err = f
        .predict(array![1.0, 0.0].view(), transition().view())
        .unwrap_err();
    assert!(err.to_string().contains("states"), "{err}");
}

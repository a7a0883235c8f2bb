//! The model agent's greedy pick: the least predicted distance among candidate actions, with its
//! ties, when it is below the distance now (only a predicted improvement counts).

/// The least of `scored` (action, E d') below `d0`, its actions in `ties`; None when none is below
/// `d0` (an action that never moved ties with |g| and is no reason to pulse).
pub fn least(scored: impl Iterator<Item = (usize, f32)>, d0: f32, ties: &mut Vec<usize>) -> Option<f32> {
    ties.clear();
    let mut best = d0;
    for (a, p) in scored {
        if p < best {
            best = p;
            ties.clear();
        }
        if p == best && p < d0 {
            ties.push(a);
        }
    }
    (!ties.is_empty()).then_some(best)
}

#[cfg(test)]
mod tests {
    use super::least;

    #[test]
    fn ties_below_the_distance_now_and_nothing_at_it() {
        let mut ties = Vec::new();
        assert_eq!(least([(0, 2.0), (1, 1.5), (2, 1.5), (3, 2.5)].into_iter(), 2.0, &mut ties), Some(1.5));
        assert_eq!(ties, [1, 2]);
        assert_eq!(least([(0, 2.0), (1, 2.0)].into_iter(), 2.0, &mut ties), None);
        assert!(ties.is_empty());
    }
}

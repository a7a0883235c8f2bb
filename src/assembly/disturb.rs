//! Disturbances: a block knocked off its site by a move that was not its own. Every overview is
//! compared with the sites the last one showed filled; one that is open now counts, unless it is
//! the site the last move was for.

/// A lab position, nm.
type Point = (f64, f64);

/// The sites of `last_filled` that no block of their species fills now (within `radius` nm in
/// `seen`, every detection with its species), other than `own`, the last move's site.
pub fn disturbed(
    last_filled: &[usize],
    own: Option<usize>,
    sites: &[Point],
    site_species: &[usize],
    seen: &[(Point, usize)],
    radius: f64,
) -> Vec<usize> {
    let kind = |s: usize| site_species.get(s).copied().unwrap_or(0);
    let filled = |s: usize| {
        seen.iter()
            .any(|&(p, k)| k == kind(s) && (p.0 - sites[s].0).hypot(p.1 - sites[s].1) < radius)
    };
    last_filled
        .iter()
        .copied()
        .filter(|&s| Some(s) != own && s < sites.len() && !filled(s))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    const SITES: [Point; 3] = [(0.0, 0.0), (2.5, 0.0), (5.0, 0.0)];

    #[test]
    fn a_site_left_open_by_another_move_is_a_disturbance() {
        // Sites 0 and 1 were filled; site 1's block is now 0.5 nm off, site 0's 0.2 nm.
        let seen = [((0.2, 0.0), 0), ((3.0, 0.0), 0)];
        assert_eq!(disturbed(&[0, 1], Some(2), &SITES, &[], &seen, 0.3), vec![1]);
        assert_eq!(disturbed(&[0, 1], Some(1), &SITES, &[], &seen, 0.3), Vec::<usize>::new(), "its own move");
        assert_eq!(
            disturbed(&[], Some(2), &SITES, &[], &seen, 0.3),
            Vec::<usize>::new(),
            "nothing was filled"
        );
    }

    #[test]
    fn a_block_of_another_species_does_not_keep_a_site_filled() {
        let seen = [((0.0, 0.0), 1)];
        assert_eq!(disturbed(&[0], None, &SITES, &[0, 1, 0], &seen, 0.3), vec![0]);
        assert_eq!(disturbed(&[0], None, &SITES, &[1, 1, 0], &seen, 0.3), Vec::<usize>::new());
    }
}

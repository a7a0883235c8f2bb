//! Segmentation: threshold masks, 8-connected components, dilation.

/// Pixel indices of each 8-connected component of `mask` (row-major, `nx` columns).
pub fn components(mask: &[bool], nx: usize, ny: usize) -> Vec<Vec<usize>> {
    let mut seen = vec![false; mask.len()];
    let mut out = Vec::new();
    for start in 0..mask.len() {
        if !mask[start] || seen[start] {
            continue;
        }
        seen[start] = true;
        let (mut stack, mut comp) = (vec![start], Vec::new());
        while let Some(i) = stack.pop() {
            comp.push(i);
            for j in neighbours(i, nx, ny, 1) {
                if mask[j] && !seen[j] {
                    seen[j] = true;
                    stack.push(j);
                }
            }
        }
        out.push(comp);
    }
    out
}

/// Indices within Chebyshev distance `r` of pixel `i` (itself included).
pub fn neighbours(i: usize, nx: usize, ny: usize, r: usize) -> impl Iterator<Item = usize> {
    let (c, row) = ((i % nx) as isize, (i / nx) as isize);
    let r = r as isize;
    (-r..=r)
        .flat_map(move |dy| (-r..=r).map(move |dx| (c + dx, row + dy)))
        .filter_map(move |(x, y)| (x >= 0 && y >= 0 && (x as usize) < nx && (y as usize) < ny).then_some(y as usize * nx + x as usize))
}

/// The mask grown by `r` pixels (Chebyshev distance, a square of side 2r + 1): a row pass then a
/// column pass of a sliding count, so the cost does not grow with `r` (it was (2r + 1)² per set
/// pixel, the largest cost of a simulated manipulation).
pub fn dilate(mask: &[bool], nx: usize, ny: usize, r: usize) -> Vec<bool> {
    if nx == 0 || ny == 0 {
        return mask.to_vec();
    }
    let rows = grow_lines(mask, nx, ny, r, (1, nx));
    grow_lines(&rows, ny, nx, r, (nx, 1))
}

/// `m` lines of `n` pixels each grown by `r` along the line; `(step, line_step)` are the index
/// strides of a pixel within its line and of one line to the next.
fn grow_lines(src: &[bool], n: usize, m: usize, r: usize, (step, line_step): (usize, usize)) -> Vec<bool> {
    let mut out = vec![false; src.len()];
    for line in 0..m {
        let at = |i: usize| line * line_step + i * step;
        // Set pixels in the window [i - r, i + r] of the pixel i under way.
        let mut count = (0..=r.min(n - 1)).filter(|&i| src[at(i)]).count();
        for i in 0..n {
            out[at(i)] = count > 0;
            if i + r + 1 < n && src[at(i + r + 1)] {
                count += 1;
            }
            if i >= r && src[at(i - r)] {
                count -= 1;
            }
        }
    }
    out
}

/// True when a pixel of the component lies on the frame border.
pub fn touches_border(comp: &[usize], nx: usize, ny: usize) -> bool {
    comp.iter().any(|&i| i % nx == 0 || i % nx == nx - 1 || i / nx == 0 || i / nx == ny - 1)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn diagonal_pixels_connect_and_separate_blobs_do_not() {
        let (nx, ny) = (5, 4);
        let mut mask = vec![false; nx * ny];
        for i in [0, 6, 12, 4, 9] {
            mask[i] = true;
        }
        let mut sizes: Vec<usize> = components(&mask, nx, ny).iter().map(Vec::len).collect();
        sizes.sort();
        assert_eq!(sizes, vec![2, 3]);
    }

    /// The dilation by neighbourhoods, one set pixel at a time: what `dilate` must equal.
    fn dilate_by_neighbours(mask: &[bool], nx: usize, ny: usize, r: usize) -> Vec<bool> {
        let mut out = mask.to_vec();
        for i in (0..mask.len()).filter(|&i| mask[i]) {
            for j in neighbours(i, nx, ny, r) {
                out[j] = true;
            }
        }
        out
    }

    #[test]
    fn dilation_equals_growing_each_pixel_by_its_neighbourhood() {
        let mut state = 12345u64;
        for (nx, ny) in [(1, 1), (1, 7), (7, 1), (13, 9), (32, 17)] {
            for r in [0, 1, 2, 5, 40] {
                for density in [2, 10, 60] {
                    let mask: Vec<bool> = (0..nx * ny)
                        .map(|_| {
                            state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                            (state >> 33) % 100 < density
                        })
                        .collect();
                    assert_eq!(dilate(&mask, nx, ny, r), dilate_by_neighbours(&mask, nx, ny, r), "{nx}×{ny}, r {r}");
                }
            }
        }
    }
}

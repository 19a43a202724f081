//! Splitting a figure's series into panel groups (facets) a reader can take in: one group per
//! facet (a patrol, a map × patrol, …) and at most [`MAX_SERIES_PER_PANEL`] series per
//! panel, a crowded facet split into near-equal parts in its own order.

/// Most series one panel shows: past six lines with bands, colours and markers stop being
/// told apart at a glance.
pub const MAX_SERIES_PER_PANEL: usize = 6;

/// One panel group: a facet, or one part of a facet too crowded for one panel.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FacetPart {
    pub facet: String,
    /// 1-based part number and the number of parts of this facet.
    pub part: usize,
    pub parts: usize,
    /// Indices of the series (into the input) in this part, in input order.
    pub members: Vec<usize>,
}

impl FacetPart {
    /// The caption prefix: the facet, with "(part/parts)" when it was split.
    pub fn title(&self) -> String {
        if self.parts > 1 {
            format!("{} ({}/{})", self.facet, self.part, self.parts)
        } else {
            self.facet.clone()
        }
    }
}

/// Groups series by their facet label (`facets[i]` is series `i`'s), facets in order of first
/// appearance, and splits a facet with more than [`MAX_SERIES_PER_PANEL`] series into the
/// fewest near-equal parts that fit (earlier parts take the odd series). Every series lands
/// in exactly one part.
pub fn split_facets(facets: &[String]) -> Vec<FacetPart> {
    let mut groups: Vec<(&str, Vec<usize>)> = Vec::new();
    for (i, f) in facets.iter().enumerate() {
        match groups.iter_mut().find(|(g, _)| *g == f.as_str()) {
            Some((_, members)) => members.push(i),
            None => groups.push((f, vec![i])),
        }
    }
    let mut out = Vec::new();
    for (facet, members) in groups {
        let parts = members.len().div_ceil(MAX_SERIES_PER_PANEL);
        let (base, extra) = (members.len() / parts, members.len() % parts);
        let mut rest = members.as_slice();
        for p in 0..parts {
            let take = base + usize::from(p < extra);
            let (head, tail) = rest.split_at(take);
            rest = tail;
            out.push(FacetPart {
                facet: facet.to_owned(),
                part: p + 1,
                parts,
                members: head.to_vec(),
            });
        }
    }
    debug_assert!(
        out.iter().all(|p| p.members.len() <= MAX_SERIES_PER_PANEL),
        "a facet part over the limit"
    );
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn labels(v: &[&str]) -> Vec<String> {
        v.iter().map(|s| (*s).to_owned()).collect()
    }

    #[test]
    fn one_part_per_facet_in_first_appearance_order() {
        let parts = split_facets(&labels(&["CGG", "SEBS", "CGG", "SEBS", "CGG"]));
        assert_eq!(parts.len(), 2);
        assert_eq!(parts[0].facet, "CGG");
        assert_eq!(parts[0].members, [0, 2, 4]);
        assert_eq!(parts[1].members, [1, 3]);
        assert_eq!(parts[0].title(), "CGG");
        assert!(split_facets(&[]).is_empty());
    }

    #[test]
    fn crowded_facets_split_into_near_equal_parts_of_at_most_six() {
        for n in 1..=40 {
            let mut facets = vec!["a".to_owned(); n];
            facets.extend(vec!["b".to_owned(); 7]);
            let parts = split_facets(&facets);
            // Every series exactly once, in order, no part over the limit.
            let flat: Vec<usize> = parts.iter().flat_map(|p| p.members.clone()).collect();
            assert_eq!(flat, (0..n + 7).collect::<Vec<_>>(), "n = {n}");
            assert!(
                parts
                    .iter()
                    .all(|p| p.members.len() <= MAX_SERIES_PER_PANEL)
            );
            let a: Vec<&FacetPart> = parts.iter().filter(|p| p.facet == "a").collect();
            assert_eq!(a.len(), n.div_ceil(MAX_SERIES_PER_PANEL));
            let sizes: Vec<usize> = a.iter().map(|p| p.members.len()).collect();
            assert!(sizes.iter().max().unwrap() - sizes.iter().min().unwrap() <= 1);
            assert!(
                a.iter()
                    .enumerate()
                    .all(|(k, p)| p.part == k + 1 && p.parts == a.len())
            );
        }
        let seven = split_facets(&labels(&["x"; 7]));
        assert_eq!(seven[0].members, [0, 1, 2, 3]);
        assert_eq!(seven[1].members, [4, 5, 6]);
        assert_eq!(seven[1].title(), "x (2/2)");
        // Stable: the same input gives the same parts.
        assert_eq!(seven, split_facets(&labels(&["x"; 7])));
    }
}

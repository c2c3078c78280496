//! The skeleton graphs of the retargeting network (SPEC §4.1–4.2), derived from any skeleton.
//!
//! Nodes are edges of the skeleton (edge e joins joint parent(e+1) to joint e+1) plus a "global"
//! pseudo-edge, always last, that carries the root position. Two pooling steps merge chains of
//! degree-2 joints: level 0 (one node per edge) → level 1 (pairs merged) → the 7-node primal
//! skeleton (one node per chain: left leg, right leg, spine, neck and head, left arm, right arm,
//! and the global node).

use ug_motion::{Profile, Skeleton};

pub use ug_config::GlobalRule;

/// Why a skeleton does not give a valid primal skeleton.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GraphError {
    /// Too few joints for any edge.
    #[error("a skeleton needs at least two joints to have edges")]
    TooSmall,
    /// The chains do not form the six body parts.
    #[error(
        "the primal skeleton needs 6 chains (left leg, right leg, spine, neck and head, left arm, right arm), \
         in that order, but this skeleton gives {found}: {chains}. List the profile's joints as root, left leg, \
         right leg, spine up to the joint where neck and arms branch, neck and head, left arm, right arm"
    )]
    Chains {
        /// How many chains there are.
        found: usize,
        /// The joints at the end of each chain.
        chains: String,
    },
    /// A chain does not end where the profile says its body part ends.
    #[error("chain {index} ({part}) should end at '{expected}' but ends at '{found}'")]
    ChainEnd {
        /// Chain index.
        index: usize,
        /// The body part.
        part: &'static str,
        /// The joint the profile names.
        expected: String,
        /// The joint the chain ends at.
        found: String,
    },
}

/// The edges of a skeleton as (parent joint, child joint), edge e ending at joint e + 1.
pub fn skeleton_edges(skeleton: &Skeleton) -> Vec<(usize, usize)> {
    (1..skeleton.len()).map(|j| (skeleton.parent(j).unwrap_or(0), j)).collect()
}

/// Neighbour lists at topological distance ≤ `distance` (SPEC §4.1): two edges are at distance 1
/// when they share a joint. The returned list has one entry per edge plus the global node (last);
/// every edge within distance of edge 0 also neighbours the global node.
pub fn neighbours(edges: &[(usize, usize)], distance: usize, rule: GlobalRule) -> Vec<Vec<usize>> {
    let n = edges.len();
    let inf = usize::MAX / 2;
    let mut dist = vec![vec![inf; n]; n];
    for i in 0..n {
        for j in 0..n {
            if i == j {
                dist[i][j] = 0;
            } else {
                let (a, b) = (edges[i], edges[j]);
                if a.0 == b.0 || a.0 == b.1 || a.1 == b.0 || a.1 == b.1 {
                    dist[i][j] = 1;
                }
            }
        }
    }
    for k in 0..n {
        for i in 0..n {
            for j in 0..n {
                dist[i][j] = dist[i][j].min(dist[i][k] + dist[k][j]);
            }
        }
    }
    let mut lists: Vec<Vec<usize>> = (0..n).map(|i| (0..n).filter(|&j| dist[i][j] <= distance).collect()).collect();
    let global = n;
    let near_root = lists.first().cloned().unwrap_or_default();
    for &i in &near_root {
        lists[i].push(global);
    }
    let mut global_list = near_root;
    if rule == GlobalRule::Paper {
        global_list.push(global);
    }
    lists.push(global_list);
    lists
}

/// One pooling step: groups of input nodes (the global node's group last) and the edges of the
/// pooled level.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Pooling {
    /// For each output node, the input nodes it averages.
    pub groups: Vec<Vec<usize>>,
    /// The pooled level's edges as (parent joint, child joint); empty after the last pooling.
    pub edges: Vec<(usize, usize)>,
}

/// The chains (sequences of edges between branching joints and leaves) of a level, found by a
/// depth-first search from joint 0 that visits child edges in ascending edge index. Unlike the
/// reference implementation, a root with a single child (a "world" joint above the hips) starts
/// a chain instead of ending the search.
pub fn chains(edges: &[(usize, usize)]) -> Vec<Vec<usize>> {
    let joints = edges.iter().map(|&(a, b)| a.max(b)).max().map_or(1, |m| m + 1);
    let mut degree = vec![0usize; joints];
    for &(a, b) in edges {
        degree[a] += 1;
        degree[b] += 1;
    }
    let mut out = Vec::new();
    // Iterative form of the recursive search: (joint, sequence so far).
    let mut stack: Vec<(usize, Vec<usize>)> = vec![(0, Vec::new())];
    while let Some((j, mut seq)) = stack.pop() {
        if degree[j] > 2 && j != 0 {
            out.push(std::mem::take(&mut seq));
        }
        // A leaf ends its chain; a root with a single child is not a leaf.
        if degree[j] == 1 && j != 0 {
            out.push(seq);
            continue;
        }
        let children: Vec<usize> = (0..edges.len()).filter(|&e| edges[e].0 == j).collect();
        for &e in children.iter().rev() {
            let mut next = seq.clone();
            next.push(e);
            stack.push((edges[e].1, next));
        }
    }
    out.retain(|s| !s.is_empty());
    out
}

/// Pools a level (SPEC §4.1 steps 4–6). A non-last pooling keeps the first edge of an
/// odd-length chain alone and merges the rest in consecutive pairs; the last pooling makes each
/// chain one node. The global node (index `edges.len()`) is appended alone.
pub fn pool(edges: &[(usize, usize)], last: bool) -> Pooling {
    let mut groups = Vec::new();
    let mut new_edges = Vec::new();
    for seq in chains(edges) {
        if last {
            groups.push(seq);
            continue;
        }
        let mut rest: &[usize] = &seq;
        if seq.len() % 2 == 1 {
            groups.push(vec![seq[0]]);
            new_edges.push(edges[seq[0]]);
            rest = &seq[1..];
        }
        for pair in rest.chunks_exact(2) {
            groups.push(vec![pair[0], pair[1]]);
            new_edges.push((edges[pair[0]].0, edges[pair[1]].1));
        }
    }
    groups.push(vec![edges.len()]);
    Pooling { groups, edges: if last { Vec::new() } else { new_edges } }
}

/// Everything the networks need about one skeleton's graph.
#[derive(Clone, Debug, PartialEq)]
pub struct SkeletonGraph {
    /// Level-0 edges (one per non-root joint).
    pub edges0: Vec<(usize, usize)>,
    /// Level-0 neighbour lists (edges + global).
    pub neighbours0: Vec<Vec<usize>>,
    /// Level 0 → level 1.
    pub pool1: Pooling,
    /// Level-1 neighbour lists.
    pub neighbours1: Vec<Vec<usize>>,
    /// Level 1 → primal skeleton (7 nodes).
    pub pool2: Pooling,
    /// The discriminator's non-last pooling of level 1.
    pub pool_disc: Pooling,
    /// Joints of the skeleton.
    pub joints: usize,
}

impl SkeletonGraph {
    /// Level-0 nodes (edges + global) = joints.
    pub fn nodes0(&self) -> usize {
        self.neighbours0.len()
    }

    /// Level-1 nodes.
    pub fn nodes1(&self) -> usize {
        self.neighbours1.len()
    }
}

/// Builds the graph of a skeleton (its joints in profile order) and checks that the last pooling
/// gives the six body-part chains in the order the primal skeleton needs, ending at the
/// profile's end effectors.
pub fn build_graph(
    skeleton: &Skeleton,
    profile: &Profile,
    distance: usize,
    rule: GlobalRule,
) -> Result<SkeletonGraph, GraphError> {
    if skeleton.len() < 2 {
        return Err(GraphError::TooSmall);
    }
    let edges0 = skeleton_edges(skeleton);
    let neighbours0 = neighbours(&edges0, distance, rule);
    let pool1 = pool(&edges0, false);
    let neighbours1 = neighbours(&pool1.edges, distance, rule);
    let pool2 = pool(&pool1.edges, true);
    let pool_disc = pool(&pool1.edges, false);
    check_primal(skeleton, profile, &edges0, &pool1, &pool2)?;
    Ok(SkeletonGraph { edges0, neighbours0, pool1, neighbours1, pool2, pool_disc, joints: skeleton.len() })
}

fn check_primal(
    skeleton: &Skeleton,
    profile: &Profile,
    edges0: &[(usize, usize)],
    pool1: &Pooling,
    pool2: &Pooling,
) -> Result<(), GraphError> {
    let chain_groups = &pool2.groups[..pool2.groups.len() - 1];
    // The joint each primal chain ends at (its last level-1 edge's child).
    let ends: Vec<usize> =
        chain_groups.iter().map(|g| g.last().map_or(0, |&e1| pool1.edges.get(e1).map_or(0, |e| e.1))).collect();
    let name = |j: usize| skeleton.name(j).to_string();
    if chain_groups.len() != 6 {
        let chains = ends.iter().map(|&j| format!("…→{}", name(j))).collect::<Vec<_>>().join(", ");
        return Err(GraphError::Chains { found: chain_groups.len(), chains });
    }
    let _ = edges0;
    let ee = profile.end_effector_indices(skeleton).ok();
    let Some([left_foot, right_foot, head, left_hand, right_hand]) = ee else { return Ok(()) };
    let parts: [(usize, &'static str, Option<usize>); 6] = [
        (0, "left leg", Some(left_foot)),
        (1, "right leg", Some(right_foot)),
        (2, "spine", None),
        (3, "neck and head", Some(head)),
        (4, "left arm", Some(left_hand)),
        (5, "right arm", Some(right_hand)),
    ];
    for (index, part, effector) in parts {
        let end = ends[index];
        // A chain ends at its effector or continues past it to a leaf (ZEGGS's HeadEnd).
        if let Some(e) = effector
            && end != e
            && !skeleton.is_ancestor(e, end)
        {
            return Err(GraphError::ChainEnd { index, part, expected: name(e), found: name(end) });
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A chain of 3 edges from the root: one sequence, pooled as [0] [1,2].
    #[test]
    fn odd_chain_keeps_first_edge() {
        let edges = [(0, 1), (1, 2), (2, 3)];
        assert_eq!(chains(&edges), vec![vec![0, 1, 2]]);
        let p = pool(&edges, false);
        assert_eq!(p.groups, vec![vec![0], vec![1, 2], vec![3]]);
        assert_eq!(p.edges, vec![(0, 1), (1, 3)]);
        assert_eq!(pool(&edges, true).groups, vec![vec![0, 1, 2], vec![3]]);
    }

    #[test]
    fn global_rule() {
        let edges = [(0, 1), (1, 2)];
        let paper = neighbours(&edges, 2, GlobalRule::Paper);
        let compat = neighbours(&edges, 2, GlobalRule::Compat);
        assert_eq!(paper[2], vec![0, 1, 2]);
        assert_eq!(compat[2], vec![0, 1]);
        assert_eq!(paper[0], vec![0, 1, 2]);
    }
}

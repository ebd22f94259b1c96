//! The staged causal graph (paper section II.B.a, Figs. 5–6) and back-door adjustment sets.
//!
//! A typed DAG whose nodes carry a tier (stage 1 → stage 2 → outcome). Edges may stay inside
//! a tier (stage-2 acceleration → stage-2 speed) but never point to an earlier tier; the
//! graph is checked acyclic on construction. Adjustment sets are derived from the edges with
//! the back-door criterion and verified by an independent d-separation test.

use std::collections::{BTreeSet, VecDeque};

use serde::{Deserialize, Serialize};

use crate::error::CausalError;

/// Tier of a variable in the staged graph.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
pub enum Tier {
    /// Stage 1 (before the lane change starts): Table 1.
    Stage1 = 0,
    /// Stage 2 (the lane change itself): Table 2.
    Stage2 = 1,
    /// The outcome y (max IS in stage 3).
    Outcome = 2,
}

/// What a variable measures.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum VarKind {
    Speed,
    Acceleration,
    Distance,
    Outcome,
    /// Anything added by a caller (for example a random common cause).
    Other,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Node {
    pub name: String,
    pub tier: Tier,
    pub kind: VarKind,
}

/// Which valid back-door set to derive for a treatment.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AdjustmentRule {
    /// The treatment's parents (the minimal always-valid set without latent variables).
    Parents,
    /// Every non-descendant of the treatment that is an ancestor of the treatment or the
    /// outcome: the parents plus all confounders and outcome causes that are not mediators
    /// (precision variables reduce the nuisance noise). Default.
    #[default]
    Confounders,
    /// Every variable of an earlier tier than the treatment (all of stage 1 for a stage-2
    /// treatment): the pre-treatment set by time order, not derived from the edges. For
    /// data whose stage-2 columns are window means over the manoeuvre, every other stage-2
    /// column (gaps, accelerations, the other vehicles' speeds) can respond to a change of
    /// the treatment at the start of stage 2, so none of them may be adjusted for; the
    /// simulator's interventions are of this kind, and so are real trajectories. It is NOT
    /// a back-door set of the paper's graph (there a stage-2 acceleration causes both the
    /// stage-2 speed and `y`); it assumes that the confounding of T and y runs through
    /// stage 1. Use it with pre-treatment effect modifiers
    /// ([`crate::analysis::stage1_modifiers`]).
    EarlierTiers,
}

/// Which reconstruction of the paper's graph an analysis uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GraphVariant {
    /// [`CausalGraph::paper`]: each vehicle's stage-2 motion caused by its own stage-1 state
    /// and the gaps it is part of (default).
    #[default]
    Paper,
    /// [`CausalGraph::paper_cross_vehicle`]: the same plus the cross-vehicle paths of the
    /// paper's section IV.
    CrossVehicle,
}

impl GraphVariant {
    /// The graph of this variant.
    pub fn graph(self) -> CausalGraph {
        match self {
            GraphVariant::Paper => CausalGraph::paper(),
            GraphVariant::CrossVehicle => CausalGraph::paper_cross_vehicle(),
        }
    }
    /// The name used in reports (`paper`, `cross_vehicle`).
    pub fn name(self) -> &'static str {
        match self {
            GraphVariant::Paper => "paper",
            GraphVariant::CrossVehicle => "cross_vehicle",
        }
    }
}

/// A typed, tiered DAG.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CausalGraph {
    nodes: Vec<Node>,
    /// `children[i]` = indices of the nodes `i` points to.
    children: Vec<Vec<usize>>,
    parents: Vec<Vec<usize>>,
}

impl Default for CausalGraph {
    fn default() -> Self {
        Self::new()
    }
}

impl CausalGraph {
    pub fn new() -> Self {
        Self {
            nodes: Vec::new(),
            children: Vec::new(),
            parents: Vec::new(),
        }
    }

    pub fn add_node(
        &mut self,
        name: &str,
        tier: Tier,
        kind: VarKind,
    ) -> Result<usize, CausalError> {
        if self.index(name).is_some() {
            return Err(CausalError::DuplicateVariable(name.to_string()));
        }
        self.nodes.push(Node {
            name: name.to_string(),
            tier,
            kind,
        });
        self.children.push(Vec::new());
        self.parents.push(Vec::new());
        Ok(self.nodes.len() - 1)
    }

    /// Adds `from -> to`; rejects edges to an earlier tier and edges closing a cycle.
    /// Adding an existing edge again is a no-op.
    pub fn add_edge(&mut self, from: &str, to: &str) -> Result<(), CausalError> {
        let a = self.require(from)?;
        let b = self.require(to)?;
        if self.nodes[a].tier > self.nodes[b].tier {
            return Err(CausalError::TierViolation {
                from: from.to_string(),
                to: to.to_string(),
                from_tier: self.nodes[a].tier as usize,
                to_tier: self.nodes[b].tier as usize,
            });
        }
        if self.children[a].contains(&b) {
            return Ok(());
        }
        if a == b || self.reaches(b, a) {
            return Err(CausalError::Cycle(from.to_string()));
        }
        self.children[a].push(b);
        self.parents[b].push(a);
        Ok(())
    }

    pub fn nodes(&self) -> &[Node] {
        &self.nodes
    }
    pub fn n_edges(&self) -> usize {
        self.children.iter().map(Vec::len).sum()
    }
    pub fn index(&self, name: &str) -> Option<usize> {
        self.nodes.iter().position(|n| n.name == name)
    }
    fn require(&self, name: &str) -> Result<usize, CausalError> {
        self.index(name)
            .ok_or_else(|| CausalError::UnknownVariable(name.to_string()))
    }
    pub fn has_edge(&self, from: &str, to: &str) -> bool {
        match (self.index(from), self.index(to)) {
            (Some(a), Some(b)) => self.children[a].contains(&b),
            _ => false,
        }
    }
    /// All edges as (from, to) names.
    pub fn edges(&self) -> Vec<(&str, &str)> {
        let mut out = Vec::new();
        for (a, ch) in self.children.iter().enumerate() {
            for &b in ch {
                out.push((self.nodes[a].name.as_str(), self.nodes[b].name.as_str()));
            }
        }
        out
    }

    fn reaches(&self, from: usize, to: usize) -> bool {
        let mut seen = vec![false; self.nodes.len()];
        let mut stack = vec![from];
        while let Some(v) = stack.pop() {
            if v == to {
                return true;
            }
            if !std::mem::replace(&mut seen[v], true) {
                stack.extend(self.children[v].iter().copied());
            }
        }
        false
    }

    /// Kahn topological order; `Err(Cycle)` if the graph is not a DAG (cannot happen for
    /// graphs built through [`CausalGraph::add_edge`], checked anyway on deserialised ones).
    pub fn topological_order(&self) -> Result<Vec<usize>, CausalError> {
        let n = self.nodes.len();
        let mut indeg: Vec<usize> = self.parents.iter().map(Vec::len).collect();
        let mut queue: VecDeque<usize> = (0..n).filter(|&i| indeg[i] == 0).collect();
        let mut order = Vec::with_capacity(n);
        while let Some(v) = queue.pop_front() {
            order.push(v);
            for &c in &self.children[v] {
                indeg[c] -= 1;
                if indeg[c] == 0 {
                    queue.push_back(c);
                }
            }
        }
        if order.len() < n {
            let bad = (0..n).find(|&i| indeg[i] > 0).unwrap_or(0);
            return Err(CausalError::Cycle(self.nodes[bad].name.clone()));
        }
        Ok(order)
    }

    pub fn is_acyclic(&self) -> bool {
        self.topological_order().is_ok()
    }

    fn closure(&self, start: &[usize], up: bool) -> BTreeSet<usize> {
        let mut seen = BTreeSet::new();
        let mut stack: Vec<usize> = start.to_vec();
        while let Some(v) = stack.pop() {
            let next = if up {
                &self.parents[v]
            } else {
                &self.children[v]
            };
            for &w in next {
                if seen.insert(w) {
                    stack.push(w);
                }
            }
        }
        seen
    }

    pub fn parents_of(&self, name: &str) -> Result<Vec<&str>, CausalError> {
        let i = self.require(name)?;
        Ok(self.names(self.parents[i].iter().copied()))
    }
    /// Strict descendants of `name`.
    pub fn descendants_of(&self, name: &str) -> Result<Vec<&str>, CausalError> {
        let i = self.require(name)?;
        Ok(self.names(self.closure(&[i], false).into_iter()))
    }
    /// Strict ancestors of `name`.
    pub fn ancestors_of(&self, name: &str) -> Result<Vec<&str>, CausalError> {
        let i = self.require(name)?;
        Ok(self.names(self.closure(&[i], true).into_iter()))
    }
    fn names(&self, idx: impl Iterator<Item = usize>) -> Vec<&str> {
        let mut v: Vec<usize> = idx.collect();
        v.sort_unstable();
        v.into_iter().map(|i| self.nodes[i].name.as_str()).collect()
    }

    /// The adjustment set W for the effect of `treatment` on `outcome`, in node order.
    /// [`AdjustmentRule::Parents`] and [`AdjustmentRule::Confounders`] are derived from the
    /// edges (never hand-listed) and give sets that contain no descendant of the treatment
    /// and contain its parents, hence block every back-door path
    /// ([`CausalGraph::satisfies_backdoor`] verifies this independently);
    /// [`AdjustmentRule::EarlierTiers`] is the time-ordered pre-treatment set.
    pub fn adjustment_set(
        &self,
        treatment: &str,
        outcome: &str,
        rule: AdjustmentRule,
    ) -> Result<Vec<&str>, CausalError> {
        let t = self.require(treatment)?;
        let y = self.require(outcome)?;
        let set: BTreeSet<usize> = match rule {
            AdjustmentRule::Parents => self.parents[t].iter().copied().collect(),
            AdjustmentRule::Confounders => {
                let desc = self.closure(&[t], false);
                let anc: BTreeSet<usize> = self
                    .closure(&[t], true)
                    .union(&self.closure(&[y], true))
                    .copied()
                    .collect();
                anc.into_iter()
                    .filter(|v| *v != t && *v != y && !desc.contains(v))
                    .collect()
            }
            AdjustmentRule::EarlierTiers => (0..self.nodes.len())
                .filter(|&v| self.nodes[v].tier < self.nodes[t].tier)
                .collect(),
        };
        Ok(self.names(set.into_iter()))
    }

    /// Back-door criterion (Pearl): no member of `z` descends from `treatment`, and `z`
    /// d-separates treatment and outcome once the treatment's outgoing edges are removed.
    pub fn satisfies_backdoor(
        &self,
        treatment: &str,
        outcome: &str,
        z: &[&str],
    ) -> Result<bool, CausalError> {
        let t = self.require(treatment)?;
        let y = self.require(outcome)?;
        let zi: Vec<usize> = z
            .iter()
            .map(|n| self.require(n))
            .collect::<Result<_, _>>()?;
        let desc = self.closure(&[t], false);
        if zi.iter().any(|v| desc.contains(v) || *v == t) {
            return Ok(false);
        }
        Ok(self.d_separated_without_out_edges(t, y, &zi))
    }

    /// d-separation of `a` and `b` given `z` in the graph with `a`'s outgoing edges cut,
    /// by the moralised ancestral graph (Lauritzen).
    fn d_separated_without_out_edges(&self, a: usize, b: usize, z: &[usize]) -> bool {
        let n = self.nodes.len();
        // parents in the mutilated graph: edges out of `a` removed
        let par = |v: usize| -> Vec<usize> {
            self.parents[v]
                .iter()
                .copied()
                .filter(|&p| p != a)
                .collect()
        };
        let mut keep = vec![false; n];
        let mut stack: Vec<usize> = vec![a, b];
        stack.extend_from_slice(z);
        while let Some(v) = stack.pop() {
            if !std::mem::replace(&mut keep[v], true) {
                stack.extend(par(v));
            }
        }
        let mut adj = vec![BTreeSet::new(); n];
        for v in (0..n).filter(|&v| keep[v]) {
            let ps = par(v);
            for &p in &ps {
                adj[v].insert(p);
                adj[p].insert(v);
            }
            for (k, &p) in ps.iter().enumerate() {
                for &q in &ps[k + 1..] {
                    adj[p].insert(q);
                    adj[q].insert(p);
                }
            }
        }
        let mut blocked = vec![false; n];
        for &v in z {
            blocked[v] = true;
        }
        let mut seen = vec![false; n];
        let mut stack = vec![a];
        seen[a] = true;
        while let Some(v) = stack.pop() {
            if v == b {
                return false;
            }
            for &w in &adj[v] {
                if keep[w] && !blocked[w] && !seen[w] {
                    seen[w] = true;
                    stack.push(w);
                }
            }
        }
        true
    }

    /// Graphviz DOT, one cluster per tier.
    pub fn to_dot(&self) -> String {
        let mut s =
            String::from("digraph cautraj {\n  rankdir=LR;\n  node [shape=box, fontsize=10];\n");
        for (tier, label) in [
            (Tier::Stage1, "stage 1"),
            (Tier::Stage2, "stage 2"),
            (Tier::Outcome, "outcome"),
        ] {
            s.push_str(&format!(
                "  subgraph cluster_{} {{\n    label=\"{label}\";\n",
                tier as usize
            ));
            for n in self.nodes.iter().filter(|n| n.tier == tier) {
                s.push_str(&format!("    \"{}\";\n", n.name));
            }
            s.push_str("  }\n");
        }
        for (a, b) in self.edges() {
            s.push_str(&format!("  \"{a}\" -> \"{b}\";\n"));
        }
        s.push_str("}\n");
        s
    }

    /// Mermaid flowchart, one subgraph per tier.
    pub fn to_mermaid(&self) -> String {
        let mut s = String::from("flowchart LR\n");
        for (tier, label) in [
            (Tier::Stage1, "stage1"),
            (Tier::Stage2, "stage2"),
            (Tier::Outcome, "outcome"),
        ] {
            s.push_str(&format!("  subgraph {label}\n"));
            for n in self.nodes.iter().filter(|n| n.tier == tier) {
                s.push_str(&format!("    {}[\"{}\"]\n", n.name, n.name));
            }
            s.push_str("  end\n");
        }
        for (a, b) in self.edges() {
            s.push_str(&format!("  {a} --> {b}\n"));
        }
        s
    }

    /// The paper's staged graph (Figs. 5–6) over the Table 1 and Table 2 columns and `y`.
    ///
    /// Per vehicle v ∈ {lc, ft, bt} and component c ∈ {x, y}: the stage-1 speed v_vc1, the
    /// stage-1 acceleration v_ac1 and every stage-1 and stage-2 distance involving v drive
    /// the stage-2 acceleration v_ac2 (the driver's decision, Fig. 5); v_vc1, v_ac1 and
    /// v_ac2 drive the stage-2 speed v_vc2. FO has no stage-2 acceleration in Table 2, so
    /// its stage-1 speed, acceleration and distance drive fo_vc2 directly. A stage-2
    /// distance is the stage-1 distance carried forward by the stage-1 speeds of the two
    /// vehicles involved (the gap the driver sees when deciding). Every stage-2 variable
    /// drives y (IS depends on speeds, accelerations and distances).
    pub fn paper() -> Self {
        Self::paper_with(cautraj_core::table::OUTCOME)
            .expect("the paper graph is a valid tiered DAG")
    }

    /// [`CausalGraph::paper`] with the cross-vehicle paths the paper describes in its
    /// section IV (a surrounding vehicle's speed first changes the LCV's longitudinal
    /// acceleration, which in turn changes the final risk): edges from the stage-2
    /// longitudinal speeds of FO, FT and BT to the LCV's stage-2 longitudinal acceleration.
    /// For an SV speed treatment the LCV's stage-2 acceleration and speed become mediators,
    /// so the default adjustment rule no longer holds them fixed. Like the default graph,
    /// this is a reconstruction: the paper draws its graph but lists no edges.
    pub fn paper_cross_vehicle() -> Self {
        let mut g = Self::paper();
        for sv in ["fo", "ft", "bt"] {
            g.add_edge(&format!("{sv}_vx2"), "lc_ax2")
                .expect("the cross-vehicle nodes exist");
        }
        g.topological_order()
            .expect("the cross-vehicle edges stay within stage 2 and keep the graph acyclic");
        g
    }

    fn paper_with(outcome: &str) -> Result<Self, CausalError> {
        use cautraj_core::table::{TABLE1_COLUMNS, TABLE2_COLUMNS};
        let mut g = Self::new();
        let kind = |name: &str| {
            if name.starts_with("d_") {
                VarKind::Distance
            } else if name.contains("_a") {
                VarKind::Acceleration
            } else {
                VarKind::Speed
            }
        };
        for c in TABLE1_COLUMNS {
            g.add_node(c, Tier::Stage1, kind(c))?;
        }
        for c in TABLE2_COLUMNS {
            g.add_node(c, Tier::Stage2, kind(c))?;
        }
        g.add_node(outcome, Tier::Outcome, VarKind::Outcome)?;

        // distance name stems and the vehicles they involve, with the speed component that
        // moves them
        let dist: [(&str, [&str; 2], char); 6] = [
            ("d_lc_fo", ["lc", "fo"], 'x'),
            ("d_lc_ftx", ["lc", "ft"], 'x'),
            ("d_lc_fty", ["lc", "ft"], 'y'),
            ("d_lc_btx", ["lc", "bt"], 'x'),
            ("d_lc_bty", ["lc", "bt"], 'y'),
            ("d_ft_bt", ["ft", "bt"], 'x'),
        ];
        for (stem, vs, c) in dist {
            let d2 = format!("{stem}2");
            g.add_edge(&format!("{stem}1"), &d2)?;
            for v in vs {
                g.add_edge(&format!("{v}_v{c}1"), &d2)?;
            }
        }
        for v in ["lc", "ft", "bt", "fo"] {
            let involved: Vec<&str> = dist
                .iter()
                .filter(|(_, vs, _)| vs.contains(&v))
                .map(|(s, _, _)| *s)
                .collect();
            for c in ['x', 'y'] {
                let v1 = format!("{v}_v{c}1");
                let a1 = format!("{v}_a{c}1");
                let v2 = format!("{v}_v{c}2");
                let a2 = format!("{v}_a{c}2");
                // the node receiving the decision: stage-2 acceleration, or FO's speed
                let decision = if g.index(&a2).is_some() {
                    a2.clone()
                } else {
                    v2.clone()
                };
                g.add_edge(&v1, &decision)?;
                g.add_edge(&a1, &decision)?;
                for stem in &involved {
                    g.add_edge(&format!("{stem}1"), &decision)?;
                    g.add_edge(&format!("{stem}2"), &decision)?;
                }
                if decision != v2 {
                    g.add_edge(&v1, &v2)?;
                    g.add_edge(&a1, &v2)?;
                    g.add_edge(&a2, &v2)?;
                }
            }
        }
        for c in TABLE2_COLUMNS {
            g.add_edge(c, outcome)?;
        }
        g.topological_order()?;
        Ok(g)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use cautraj_core::table::{OUTCOME, TREATMENTS};
    use proptest::prelude::*;

    #[test]
    fn the_cross_vehicle_variant_makes_the_lcv_acceleration_a_mediator() {
        let p = CausalGraph::paper();
        let c = GraphVariant::CrossVehicle.graph();
        assert!(c.is_acyclic());
        assert_eq!(c.n_edges(), p.n_edges() + 3);
        for sv in ["fo_vx2", "ft_vx2", "bt_vx2"] {
            assert!(c.has_edge(sv, "lc_ax2") && !p.has_edge(sv, "lc_ax2"));
            let wp = p
                .adjustment_set(sv, OUTCOME, AdjustmentRule::Confounders)
                .unwrap();
            let wc = c
                .adjustment_set(sv, OUTCOME, AdjustmentRule::Confounders)
                .unwrap();
            // the paper graph holds the LCV's stage-2 motion fixed; the variant does not
            assert!(
                wp.contains(&"lc_ax2") && wp.contains(&"lc_vx2"),
                "{sv}: {wp:?}"
            );
            assert!(
                !wc.contains(&"lc_ax2") && !wc.contains(&"lc_vx2"),
                "{sv}: {wc:?}"
            );
            assert!(c.satisfies_backdoor(sv, OUTCOME, &wc).unwrap());
        }
        assert_eq!(GraphVariant::default().graph(), p);
    }

    #[test]
    fn paper_graph_is_a_tiered_dag() {
        let g = CausalGraph::paper();
        assert_eq!(g.nodes().len(), 22 + 20 + 1);
        assert!(g.is_acyclic());
        for (a, b) in g.edges() {
            let ta = g.nodes()[g.index(a).unwrap()].tier;
            let tb = g.nodes()[g.index(b).unwrap()].tier;
            assert!(ta <= tb, "{a} -> {b}");
        }
        assert!(g.has_edge("lc_ax2", "lc_vx2"));
        assert!(g.has_edge("d_lc_ftx2", "ft_ax2"));
        assert!(g.has_edge("fo_vx1", "fo_vx2"));
        assert!(!g.has_edge("lc_vx2", "d_lc_fo2"));
    }

    #[test]
    fn adjustment_sets_are_valid_backdoor_sets_and_exclude_descendants() {
        let g = CausalGraph::paper();
        for t in TREATMENTS {
            for rule in [AdjustmentRule::Parents, AdjustmentRule::Confounders] {
                let w = g.adjustment_set(t, OUTCOME, rule).unwrap();
                assert!(!w.is_empty());
                assert!(
                    g.satisfies_backdoor(t, OUTCOME, &w).unwrap(),
                    "{t} {rule:?}"
                );
                let desc = g.descendants_of(t).unwrap();
                assert!(w.iter().all(|v| !desc.contains(v) && *v != t));
            }
            // the empty set does not block the stage-1 confounding
            assert!(!g.satisfies_backdoor(t, OUTCOME, &[]).unwrap(), "{t}");
        }
        // a mediator is never allowed
        assert!(
            !g.satisfies_backdoor("lc_ax2", OUTCOME, &["lc_vx2", "lc_vx1"])
                .unwrap()
        );
    }

    #[test]
    fn earlier_tiers_is_stage_one_and_not_a_backdoor_set_of_the_paper_graph() {
        use cautraj_core::table::TABLE1_COLUMNS;
        let g = CausalGraph::paper();
        for t in TREATMENTS {
            let w = g
                .adjustment_set(t, OUTCOME, AdjustmentRule::EarlierTiers)
                .unwrap();
            let mut want: Vec<&str> = TABLE1_COLUMNS.to_vec();
            want.sort_unstable();
            let mut got = w.clone();
            got.sort_unstable();
            assert_eq!(got, want, "{t}");
        }
        // in the paper's graph lc_ax2 -> lc_vx2 and lc_ax2 -> y: stage 1 alone leaves that
        // back-door path open (the rule rests on time order, not on these edges)
        let w = g
            .adjustment_set("lc_vx2", OUTCOME, AdjustmentRule::EarlierTiers)
            .unwrap();
        assert!(!g.satisfies_backdoor("lc_vx2", OUTCOME, &w).unwrap());
        // a stage-1 variable has no earlier tier
        assert!(
            g.adjustment_set("lc_vx1", OUTCOME, AdjustmentRule::EarlierTiers)
                .unwrap()
                .is_empty()
        );
    }

    #[test]
    fn rejects_cycles_and_tier_violations() {
        let mut g = CausalGraph::new();
        g.add_node("a", Tier::Stage1, VarKind::Speed).unwrap();
        g.add_node("b", Tier::Stage2, VarKind::Speed).unwrap();
        g.add_node("c", Tier::Stage2, VarKind::Speed).unwrap();
        g.add_edge("a", "b").unwrap();
        g.add_edge("b", "c").unwrap();
        assert!(matches!(g.add_edge("c", "b"), Err(CausalError::Cycle(_))));
        assert!(matches!(
            g.add_edge("b", "a"),
            Err(CausalError::TierViolation { .. })
        ));
        assert!(matches!(
            g.add_edge("a", "zz"),
            Err(CausalError::UnknownVariable(_))
        ));
        assert!(matches!(
            g.add_node("a", Tier::Stage1, VarKind::Speed),
            Err(CausalError::DuplicateVariable(_))
        ));
    }

    #[test]
    fn classic_backdoor_examples() {
        // confounder z -> t, z -> y, t -> m -> y, collider t -> c <- y
        let mut g = CausalGraph::new();
        for n in ["z", "t", "m", "c", "y"] {
            g.add_node(n, Tier::Stage1, VarKind::Other).unwrap();
        }
        for (a, b) in [
            ("z", "t"),
            ("z", "y"),
            ("t", "m"),
            ("m", "y"),
            ("t", "c"),
            ("y", "c"),
        ] {
            g.add_edge(a, b).unwrap();
        }
        assert!(g.satisfies_backdoor("t", "y", &["z"]).unwrap());
        assert!(!g.satisfies_backdoor("t", "y", &[]).unwrap());
        assert!(!g.satisfies_backdoor("t", "y", &["z", "c"]).unwrap());
        assert_eq!(
            g.adjustment_set("t", "y", AdjustmentRule::Confounders)
                .unwrap(),
            vec!["z"]
        );
    }

    #[test]
    fn exports_mention_every_edge() {
        let g = CausalGraph::paper();
        let dot = g.to_dot();
        let mmd = g.to_mermaid();
        for (a, b) in g.edges() {
            assert!(dot.contains(&format!("\"{a}\" -> \"{b}\"")));
            assert!(mmd.contains(&format!("{a} --> {b}")));
        }
        assert!(dot.starts_with("digraph") && dot.trim_end().ends_with('}'));
    }

    proptest! {
        // random tiered DAGs: the derived sets always pass the independent d-separation check
        #[test]
        fn derived_sets_pass_backdoor(edges in proptest::collection::vec((0usize..8, 0usize..8), 0..30)) {
            let mut g = CausalGraph::new();
            for i in 0..8 {
                g.add_node(&format!("v{i}"), Tier::Stage1, VarKind::Other).unwrap();
            }
            g.add_node("y", Tier::Outcome, VarKind::Outcome).unwrap();
            for (a, b) in edges {
                let (a, b) = (a.min(b), a.max(b));
                if a != b {
                    g.add_edge(&format!("v{a}"), &format!("v{b}")).unwrap();
                }
            }
            for i in 0..8 {
                g.add_edge(&format!("v{i}"), "y").unwrap();
            }
            prop_assert!(g.is_acyclic());
            for i in 0..8 {
                let t = format!("v{i}");
                for rule in [AdjustmentRule::Parents, AdjustmentRule::Confounders] {
                    let w = g.adjustment_set(&t, "y", rule).unwrap();
                    prop_assert!(g.satisfies_backdoor(&t, "y", &w).unwrap());
                }
            }
        }
    }
}

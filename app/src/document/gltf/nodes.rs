//! The node hierarchy: which nodes a file places, and where.
//!
//! glTF nodes must form disjoint trees. A file that breaks that is told which way it does (a
//! cycle, with its nodes, or a node with two parents, with both), and a legal tree is walked
//! at any depth: every step here is iterative and linear in the number of nodes, so a chain of
//! a hundred thousand nested nodes loads as quickly as a flat list.

use super::{array, get_u64};
use glam::{Mat4, Quat, Vec3};
use serde_json::Value;

/// Local transform of a node: its matrix, or T·R·S.
fn node_transform(node: &Value) -> Result<Mat4, String> {
    let floats = |key: &str, n: usize| -> Result<Option<Vec<f32>>, String> {
        match node.get(key) {
            None => Ok(None),
            Some(v) => {
                let xs: Option<Vec<f32>> = v.as_array().map(|a| {
                    a.iter()
                        .filter_map(Value::as_f64)
                        .map(|x| x as f32)
                        .collect()
                });
                match xs {
                    Some(xs) if xs.len() == n && xs.iter().all(|x| x.is_finite()) => Ok(Some(xs)),
                    _ => Err(format!("node {key} must be {n} finite numbers")),
                }
            }
        }
    };
    if let Some(m) = floats("matrix", 16)? {
        return Ok(Mat4::from_cols_slice(&m));
    }
    let t = floats("translation", 3)?.map_or(Vec3::ZERO, |v| Vec3::from_slice(&v));
    let r = floats("rotation", 4)?.map_or(Quat::IDENTITY, |v| Quat::from_slice(&v).normalize());
    let s = floats("scale", 3)?.map_or(Vec3::ONE, |v| Vec3::from_slice(&v));
    Ok(Mat4::from_scale_rotation_translation(s, r, t))
}

/// Each node's children, every index checked to exist.
fn children(nodes: &[Value]) -> Result<Vec<Vec<usize>>, String> {
    nodes
        .iter()
        .enumerate()
        .map(|(n, node)| {
            array(node, "children")
                .iter()
                .filter_map(Value::as_u64)
                .map(|c| match usize::try_from(c) {
                    Ok(c) if c < nodes.len() => Ok(c),
                    _ => Err(format!("node {n} has child {c}, which does not exist")),
                })
                .collect()
        })
        .collect()
}

/// "node 3 → 4 → 3", shortened in the middle when the cycle is long.
fn describe_cycle(path: &[usize]) -> String {
    let names = |ns: &[usize]| {
        ns.iter()
            .map(usize::to_string)
            .collect::<Vec<_>>()
            .join(" → ")
    };
    let body = if path.len() <= 8 {
        names(path)
    } else {
        format!(
            "{} → … ({} nodes in all) → {}",
            names(&path[..4]),
            path.len(),
            names(&path[path.len() - 2..])
        )
    };
    format!("node {body} → {}", path[0])
}

/// Finds a cycle anywhere in the hierarchy: a node reached again while it is on its own
/// ancestor path. Depth-first from every node, with an explicit stack.
fn find_cycle(children: &[Vec<usize>]) -> Option<Vec<usize>> {
    #[derive(Clone, Copy, PartialEq)]
    enum Mark {
        New,
        OnPath,
        Done,
    }
    let mut mark = vec![Mark::New; children.len()];
    // (node, how many of its children have been followed)
    let mut path: Vec<(usize, usize)> = Vec::new();
    for start in 0..children.len() {
        if mark[start] != Mark::New {
            continue;
        }
        mark[start] = Mark::OnPath;
        path.push((start, 0));
        while let Some(top) = path.last_mut() {
            let (n, next) = *top;
            match children[n].get(next) {
                Some(&c) => {
                    top.1 += 1;
                    match mark[c] {
                        Mark::New => {
                            mark[c] = Mark::OnPath;
                            path.push((c, 0));
                        }
                        Mark::OnPath => {
                            let from = path.iter().position(|&(p, _)| p == c).unwrap_or(0);
                            return Some(path[from..].iter().map(|&(p, _)| p).collect());
                        }
                        Mark::Done => {}
                    }
                }
                None => {
                    mark[n] = Mark::Done;
                    path.pop();
                }
            }
        }
    }
    None
}

/// Each node's parent, or the first node with two (or listed twice by one).
fn parents(children: &[Vec<usize>]) -> Result<Vec<Option<usize>>, String> {
    let mut parent = vec![None; children.len()];
    for (p, cs) in children.iter().enumerate() {
        for &c in cs {
            match parent[c] {
                None => parent[c] = Some(p),
                Some(q) if q == p => {
                    return Err(format!("node {p} lists node {c} as its child twice"));
                }
                Some(q) => {
                    return Err(format!(
                        "node {c} has two parents, nodes {q} and {p} (glTF nodes must form trees)"
                    ));
                }
            }
        }
    }
    Ok(parent)
}

/// The roots to place: the default scene's (or every scene's), else every node without a
/// parent. A node listed twice (in two scenes, say) is placed once.
fn roots(json: &Value, parent: &[Option<usize>]) -> Result<Vec<usize>, String> {
    let scenes = array(json, "scenes");
    if scenes.is_empty() {
        return Ok((0..parent.len()).filter(|&n| parent[n].is_none()).collect());
    }
    let chosen: Vec<(usize, &Value)> = match get_u64(json, "scene") {
        Some(s) => {
            let scene = usize::try_from(s)
                .ok()
                .and_then(|i| scenes.get(i))
                .ok_or_else(|| format!("scene {s} does not exist"))?;
            vec![(s as usize, scene)]
        }
        None => scenes.iter().enumerate().collect(),
    };
    let mut listed = vec![false; parent.len()];
    let mut roots = Vec::new();
    for (s, scene) in chosen {
        for r in array(scene, "nodes").iter().filter_map(Value::as_u64) {
            let n = usize::try_from(r)
                .ok()
                .filter(|&n| n < parent.len())
                .ok_or_else(|| format!("scene {s} lists node {r}, which does not exist"))?;
            if let Some(p) = parent[n] {
                return Err(format!(
                    "scene {s} lists node {n} as a root, but it is a child of node {p}"
                ));
            }
            if !std::mem::replace(&mut listed[n], true) {
                roots.push(n);
            }
        }
    }
    Ok(roots)
}

/// Every node the file places, with its world transform, depth-first in file order (so sets
/// and instances are numbered as the scene lists them).
pub fn placed(json: &Value) -> Result<Vec<(usize, Mat4)>, String> {
    let nodes = array(json, "nodes");
    let children = children(nodes)?;
    if let Some(cycle) = find_cycle(&children) {
        return Err(format!(
            "the node hierarchy has a cycle: {}",
            describe_cycle(&cycle)
        ));
    }
    let parent = parents(&children)?;
    let mut out = Vec::new();
    let mut stack: Vec<(usize, Mat4)> = roots(json, &parent)?
        .into_iter()
        .rev()
        .map(|r| (r, Mat4::IDENTITY))
        .collect();
    while let Some((n, parent_world)) = stack.pop() {
        let local = node_transform(&nodes[n]).map_err(|e| format!("node {n}: {e}"))?;
        let world = parent_world * local;
        stack.extend(children[n].iter().rev().map(|&c| (c, world)));
        out.push((n, world));
    }
    Ok(out)
}

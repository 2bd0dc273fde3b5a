//! A small glTF evaluator written from the specification, independent of canter's writer:
//! decodes accessors (sparse, normalised integers), composes the node tree from the
//! animation's keys, and poses a mesh as a viewer does (morph targets, then skinning).

use glam::{DMat4, DQuat, DVec3};
use gltf::json;
use std::collections::HashMap;

/// A parsed GLB: its JSON and its binary chunk.
pub struct Gltf {
    pub root: json::Root,
    pub bin: Vec<u8>,
}

impl Gltf {
    pub fn parse(bytes: &[u8]) -> Gltf {
        let glb = gltf::binary::Glb::from_slice(bytes).expect("GLB");
        let root: json::Root = serde_json::from_slice(&glb.json).expect("glTF JSON");
        Gltf {
            root,
            bin: glb.bin.map(|b| b.to_vec()).unwrap_or_default(),
        }
    }

    /// Accessor `index` as f64 components, normalised integers mapped to [-1, 1] or [0, 1].
    pub fn accessor(&self, index: usize) -> Vec<Vec<f64>> {
        let a = &self.root.accessors[index];
        let n = a.count.0 as usize;
        let width = a.type_.unwrap().multiplicity();
        let ct = a.component_type.unwrap().0;
        let size = ct.size();
        let decode = |bytes: &[u8]| -> f64 {
            use json::accessor::ComponentType as C;
            let raw = match ct {
                C::I8 => bytes[0] as i8 as f64,
                C::U8 => bytes[0] as f64,
                C::I16 => i16::from_le_bytes([bytes[0], bytes[1]]) as f64,
                C::U16 => u16::from_le_bytes([bytes[0], bytes[1]]) as f64,
                C::U32 => u32::from_le_bytes(bytes[..4].try_into().unwrap()) as f64,
                C::F32 => f32::from_le_bytes(bytes[..4].try_into().unwrap()) as f64,
            };
            if !a.normalized {
                return raw;
            }
            match ct {
                C::I8 => (raw / 127.0).max(-1.0),
                C::U8 => raw / 255.0,
                C::I16 => (raw / 32767.0).max(-1.0),
                C::U16 => raw / 65535.0,
                _ => raw,
            }
        };
        let view_bytes = |view: usize, offset: usize| -> (&[u8], usize) {
            let v = &self.root.buffer_views[view];
            let start = v.byte_offset.map_or(0, |o| o.0 as usize) + offset;
            let stride = v.byte_stride.map_or(width * size, |s| s.0);
            (&self.bin[start..], stride)
        };
        let mut out = vec![vec![0.0; width]; n];
        if let Some(view) = a.buffer_view {
            let (bytes, stride) =
                view_bytes(view.value(), a.byte_offset.map_or(0, |o| o.0 as usize));
            for (i, e) in out.iter_mut().enumerate() {
                for (k, c) in e.iter_mut().enumerate() {
                    *c = decode(&bytes[i * stride + k * size..]);
                }
            }
        }
        if let Some(s) = &a.sparse {
            let m = s.count.0 as usize;
            let (ib, _) = view_bytes(
                s.indices.buffer_view.value(),
                s.indices.byte_offset.0 as usize,
            );
            let isize_ = s.indices.component_type.unwrap().0.size();
            let (vb, _) = view_bytes(
                s.values.buffer_view.value(),
                s.values.byte_offset.0 as usize,
            );
            for j in 0..m {
                let b = &ib[j * isize_..];
                let i = match isize_ {
                    1 => b[0] as usize,
                    2 => u16::from_le_bytes([b[0], b[1]]) as usize,
                    _ => u32::from_le_bytes(b[..4].try_into().unwrap()) as usize,
                };
                for k in 0..width {
                    out[i][k] = decode(&vb[(j * width + k) * size..]);
                }
            }
        }
        out
    }

    pub fn node_named(&self, name: &str) -> usize {
        self.root
            .nodes
            .iter()
            .position(|n| n.name.as_deref() == Some(name))
            .unwrap_or_else(|| panic!("no node {name}"))
    }

    /// Every node's local TRS at key `key` of animation 0 (static TRS where not animated),
    /// and the morph weights of the animated nodes.
    fn at_key(&self, key: usize) -> (Vec<DMat4>, HashMap<usize, Vec<f64>>) {
        let mut t: Vec<DVec3> = Vec::new();
        let mut r: Vec<DQuat> = Vec::new();
        let mut s: Vec<DVec3> = Vec::new();
        for n in &self.root.nodes {
            let v = |a: Option<[f32; 3]>, d: f64| {
                a.map_or(DVec3::splat(d), |x| {
                    DVec3::new(x[0] as f64, x[1] as f64, x[2] as f64)
                })
            };
            t.push(v(n.translation, 0.0));
            s.push(v(n.scale, 1.0));
            r.push(n.rotation.map_or(DQuat::IDENTITY, |q| {
                DQuat::from_xyzw(q.0[0] as f64, q.0[1] as f64, q.0[2] as f64, q.0[3] as f64)
            }));
        }
        let mut weights = HashMap::new();
        if let Some(anim) = self.root.animations.first() {
            for c in &anim.channels {
                let node = c.target.node.value();
                let sampler = &anim.samplers[c.sampler.value()];
                let out = self.accessor(sampler.output.value());
                let keys = self.root.accessors[sampler.input.value()].count.0 as usize;
                use json::animation::Property as P;
                match c.target.path.unwrap() {
                    P::Translation => t[node] = DVec3::from_slice(&out[key]),
                    P::Scale => s[node] = DVec3::from_slice(&out[key]),
                    P::Rotation => {
                        let q = &out[key];
                        r[node] = DQuat::from_xyzw(q[0], q[1], q[2], q[3]).normalize();
                    }
                    P::MorphTargetWeights => {
                        let per = out.len() / keys;
                        weights.insert(
                            node,
                            out[key * per..(key + 1) * per]
                                .iter()
                                .map(|x| x[0])
                                .collect(),
                        );
                    }
                }
            }
        }
        let local = (0..t.len())
            .map(|i| DMat4::from_scale_rotation_translation(s[i], r[i], t[i]))
            .collect();
        (local, weights)
    }

    /// Every node's global transform from the locals.
    fn globals(&self, local: &[DMat4]) -> Vec<DMat4> {
        let mut parent = vec![None; local.len()];
        for (i, n) in self.root.nodes.iter().enumerate() {
            for c in n.children.iter().flatten() {
                parent[c.value()] = Some(i);
            }
        }
        fn global(i: usize, parent: &[Option<usize>], local: &[DMat4]) -> DMat4 {
            match parent[i] {
                Some(p) => global(p, parent, local) * local[i],
                None => local[i],
            }
        }
        (0..local.len())
            .map(|i| global(i, &parent, local))
            .collect()
    }

    /// The world positions of node `node`'s mesh at key `key`, as a viewer draws them.
    pub fn posed(&self, node: usize, key: usize) -> Vec<DVec3> {
        let (local, weights) = self.at_key(key);
        let globals = self.globals(&local);
        let n = &self.root.nodes[node];
        let mesh = &self.root.meshes[n.mesh.expect("a mesh").value()];
        let prim = &mesh.primitives[0];
        let attr = |sem: json::mesh::Semantic| {
            prim.attributes
                .get(&json::validation::Checked::Valid(sem))
                .map(|a| self.accessor(a.value()))
        };
        let mut p: Vec<DVec3> = attr(json::mesh::Semantic::Positions)
            .expect("positions")
            .iter()
            .map(|x| DVec3::from_slice(x))
            .collect();
        let w = weights
            .get(&node)
            .cloned()
            .or_else(|| {
                mesh.weights
                    .as_ref()
                    .map(|w| w.iter().map(|x| *x as f64).collect())
            })
            .unwrap_or_default();
        for (t, target) in prim.targets.iter().flatten().enumerate() {
            let wt = w.get(t).copied().unwrap_or(0.0);
            if wt == 0.0 {
                continue;
            }
            let d = self.accessor(target.positions.expect("target positions").value());
            for (q, d) in p.iter_mut().zip(&d) {
                *q += DVec3::from_slice(d) * wt;
            }
        }
        match n.skin {
            Some(skin) => {
                let skin = &self.root.skins[skin.value()];
                let ibm = self.accessor(skin.inverse_bind_matrices.expect("IBMs").value());
                let joint_mats: Vec<DMat4> = skin
                    .joints
                    .iter()
                    .zip(&ibm)
                    .map(|(j, m)| globals[j.value()] * DMat4::from_cols_slice(m))
                    .collect();
                let joints = attr(json::mesh::Semantic::Joints(0)).expect("JOINTS_0");
                let jw = attr(json::mesh::Semantic::Weights(0)).expect("WEIGHTS_0");
                p.iter()
                    .enumerate()
                    .map(|(v, q)| {
                        let mut m = DMat4::ZERO;
                        for k in 0..4 {
                            m += joint_mats[joints[v][k] as usize] * jw[v][k];
                        }
                        m.transform_point3(*q)
                    })
                    .collect()
            }
            None => p
                .iter()
                .map(|q| globals[node].transform_point3(*q))
                .collect(),
        }
    }
}

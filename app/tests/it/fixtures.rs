//! Paths of the test fixtures and a scratch folder per test.

use std::path::{Path, PathBuf};

/// `assets/fixtures/<rel>`.
pub fn fixture(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../assets/fixtures")
        .join(rel)
}

/// Every mesh fixture that must import.
pub const MESHES: &[&str] = &[
    "Box/glTF/Box.gltf",
    "Box/glTF-Binary/Box.glb",
    "Box/glTF-Embedded/Box.gltf",
    "BoxInterleaved/glTF/BoxInterleaved.gltf",
    "BoxInterleaved/glTF-Binary/BoxInterleaved.glb",
    "SimpleMeshes/glTF/SimpleMeshes.gltf",
    "TriangleWithoutIndices/glTF/TriangleWithoutIndices.gltf",
    "SimpleMorph/glTF/SimpleMorph.gltf",
    "SimpleSkin/glTF/SimpleSkin.gltf",
    "TextureCoordinateTest/glTF-Binary/TextureCoordinateTest.glb",
    "TextureTransformTest/glTF/TextureTransformTest.gltf",
    "CesiumMilkTruck/glTF-Binary/CesiumMilkTruck.glb",
    "spot/spot_quadrangulated.obj",
    "kenney-car-kit/sedan.obj",
];

/// A fresh, empty folder for one test's outputs.
pub fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("kelvin-it-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

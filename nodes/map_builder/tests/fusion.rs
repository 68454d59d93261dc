//! Fusion behaviour on synthetic RGB-D scenes rendered by ray casting (no networks, no bags).

use map_builder::{build_map, FramePerception, Fusion, FusionParams};
use o3dsim_msgs::frame::Intrinsics;
use o3dsim_msgs::map::Map;
use perception::types::{Detection, Mask};
use synth::fixture::BoxRoom;

/// Ground-truth detections of the room's frames (masks of at least `min_px` pixels).
fn gt(scene: &BoxRoom, min_px: usize) -> FramePerception {
    FramePerception::exact_labels(scene.labels(), min_px).expect("no model to load")
}

fn intr(w: u32, h: u32) -> Intrinsics {
    Intrinsics { width: w, height: h, fx: 0.8 * w as f64, fy: 0.8 * w as f64, cx: w as f64 / 2.0, cy: h as f64 / 2.0 }
}

/// The detection of ground-truth box `id` in `frame`, split in a left and a right half.
fn split_detection(det: &Detection) -> [Detection; 2] {
    let w = det.mask.width as usize;
    let mid = (0.5 * (det.bbox_px[0] + det.bbox_px[2])) as usize;
    let half = |left: bool| {
        let bits = det.mask.bits.iter().enumerate().map(|(i, &b)| b && ((i % w) < mid) == left).collect();
        Detection { mask: Mask { bits, ..det.mask.clone() }, ..det.clone() }
    };
    [half(true), half(false)]
}

#[test]
fn two_detections_of_one_frame_both_merge_into_the_same_instance() {
    let scene = BoxRoom::living_room(2); // sofa, table
    let intr = intr(320, 240);
    let pose = BoxRoom::orbit_pose(0, 8);
    let frame0 = scene.render(&intr, &pose, 0, 0.0);
    let frame1 = scene.render(&intr, &pose, 1, 0.0);
    let dets0: Vec<Detection> = gt(&scene, 100).perceive(&frame0).into_iter().filter(|d| d.label == "table").collect();
    assert_eq!(dets0.len(), 1, "table must be visible from pose 0");
    let mut fusion = Fusion::new(FusionParams::default()).unwrap();
    fusion.add_frame(&frame0, &dets0).unwrap();
    assert_eq!(fusion.instances().len(), 1);
    let halves = split_detection(&gt(&scene, 100).perceive(&frame1).into_iter().find(|d| d.label == "table").unwrap());
    let report = fusion.add_frame(&frame1, &halves).unwrap();
    assert_eq!((report.merged, report.created), (2, 0), "{report:?}");
    let inst = &fusion.instances()[0];
    assert_eq!(inst.num_detections(), 3);
    let got: Vec<(u32, u32)> = inst.sources.iter().map(|s| (s.frame_index, s.detection_index)).collect();
    assert_eq!(got, vec![(0, 0), (1, 0), (1, 1)]);
    assert_eq!(inst.label_histogram.get("table"), Some(&3));
}

#[test]
fn refinement_merges_duplicates_but_not_different_classes() {
    let scene = BoxRoom::living_room(3); // sofa, table, chair
    let intr = intr(320, 240);
    // match_threshold 2.0 can never be passed: every detection starts its own instance.
    let params = FusionParams {
        match_threshold: 2.0,
        refine_every_frames: 0,
        obj_min_detections: 1,
        obj_min_points: 1,
        ..Default::default()
    };
    let mut fusion = Fusion::new(params).unwrap();
    for i in 0..2 {
        let frame = scene.render(&intr, &BoxRoom::orbit_pose(0, 8), i, 0.0);
        let dets = gt(&scene, 100).perceive(&frame);
        fusion.add_frame(&frame, &dets).unwrap();
    }
    let before = fusion.instances().len();
    let objects_seen = before / 2;
    assert!(objects_seen >= 2, "{before}");
    fusion.refine(true);
    assert_eq!(fusion.instances().len(), objects_seen);
    for inst in fusion.instances() {
        assert_eq!(inst.num_detections(), 2);
        assert_eq!(inst.label_histogram.len(), 1, "{:?}", inst.label_histogram);
    }
}

#[test]
fn filter_drops_weak_instances_at_the_end() {
    let scene = BoxRoom::living_room(2);
    let intr = intr(320, 240);
    let frame = scene.render(&intr, &BoxRoom::orbit_pose(0, 8), 0, 0.0);
    let dets = gt(&scene, 100).perceive(&frame);
    let (map, stats) = build_map([frame.clone()], |_| dets.clone(), &FusionParams::default(), |_| {}).unwrap();
    // Seen once: every instance has 1 detection < obj_min_detections = 2.
    assert!(map.instances.is_empty());
    assert!(stats.filtered >= 1 && stats.skipped_background >= 1, "{stats:?}");
    assert!(!map.scene.points_m.is_empty());
}

/// Builds the map of the synthetic living room from `n_views` views and checks it against the truth.
fn check_accuracy(n_objects: usize, n_views: usize, depth_noise_m: f64) -> Map {
    let scene = BoxRoom::living_room(n_objects);
    let intr = intr(320, 240);
    let mut frames = 0;
    let mut perception = gt(&scene, 100);
    let (map, stats) = build_map(
        scene.frames(n_views, intr, depth_noise_m),
        |f| perception.perceive(f),
        &FusionParams::default(),
        |_| frames += 1,
    )
    .unwrap();
    assert_eq!(frames, n_views);
    let truth: Vec<_> = scene.objects().collect();
    let mut matched = Vec::new();
    for inst in &map.instances {
        let counts: Vec<usize> =
            truth.iter().map(|b| inst.points_m.iter().filter(|p| b.contains(p, 0.05)).count()).collect();
        let (best, &n) = counts.iter().enumerate().max_by_key(|(_, n)| **n).unwrap();
        let purity = n as f64 / inst.points_m.len() as f64;
        assert!(purity >= 0.9, "instance {} ({}) is only {:.2} one object: {counts:?}", inst.id, inst.label, purity);
        assert_eq!(inst.label, truth[best].label, "instance {}", inst.id);
        matched.push(truth[best].id);
    }
    matched.sort();
    let n_matched = matched.len();
    matched.dedup();
    assert_eq!(matched.len(), n_matched, "two instances for one object: {matched:?} stats {stats:?}");
    assert_eq!(
        map.instances.len(),
        truth.len(),
        "instances {:?} vs truth {}; stats {stats:?}",
        map.instances.iter().map(|i| (&i.label, i.points_m.len(), i.num_detections)).collect::<Vec<_>>(),
        truth.len()
    );
    map
}

#[test]
fn synthetic_room_instance_count_and_purity() {
    let map = check_accuracy(6, 24, 0.0);
    // Boxes are sensible: the table's gravity-aligned box is about 1.2 x 0.8 m and 0.75 m tall.
    let table = map.instances_with_label("table").next().unwrap();
    let s = table.obb.size_m();
    let (long, short) = (s[0].max(s[1]), s[0].min(s[1]));
    assert!((long - 1.2).abs() < 0.15 && (short - 0.8).abs() < 0.15 && (s[2] - 0.75).abs() < 0.1, "{s:?}");
    assert!(map.embeddings("text").len() == map.instances.len());
}

#[test]
fn synthetic_room_with_depth_noise_and_all_objects() {
    check_accuracy(10, 32, 0.005);
}

#[test]
fn map_from_fusion_survives_a_file_round_trip_and_renders() {
    let scene = BoxRoom::living_room(4);
    let mut perception = gt(&scene, 60);
    let (map, _) =
        build_map(scene.frames(12, intr(240, 180), 0.0), |f| perception.perceive(f), &FusionParams::default(), |_| {})
            .unwrap();
    assert!(!map.instances.is_empty());
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("room.o3dsim");
    map.save_atomic(&path).unwrap();
    let back = Map::load(&path).unwrap();
    assert_eq!(back, map);
    // The map picture every CLI command draws (goal_planner's renderer, on the map's own grid).
    let grid = goal_planner::Grid::from_map(&back, &goal_planner::GridParams::default()).expect("grid");
    let picture = goal_planner::MapPicture { map: Some(&back), plan: None, start: None, title: &[] };
    let img = goal_planner::render_map(&grid, &picture, &goal_planner::PictureOptions::default());
    assert!(img.width() > 100 && img.height() > 100);
    // Set O3DSIM_TEST_OUT=dir to keep the PNG for a look.
    if let Some(out) = std::env::var_os("O3DSIM_TEST_OUT") {
        img.save(std::path::Path::new(&out).join("synthetic_top.png")).unwrap();
    }
    let cloud = o3dsim_msgs::viz::scene_cloud(&back, o3dsim_msgs::Header::new(0, "map"));
    assert_eq!(cloud.width as usize, back.scene.points_m.len());
    let instances = o3dsim_msgs::viz::instances_cloud(&back, o3dsim_msgs::Header::new(0, "map"), false);
    assert_eq!(instances.width as usize, back.instances.iter().map(|i| i.points_m.len()).sum::<usize>());
}

/// The synthetic room (6 x 5 m inside walls at |x| = 3, |y| = 2.5, floor at z = 0) from 24
/// orbit views: the map keeps every camera pose and the free space its rays crossed.
#[test]
fn the_map_keeps_the_trajectory_and_the_observed_free_space() {
    let scene = BoxRoom::living_room(10);
    let intr = intr(160, 120);
    let frames: Vec<_> = scene.frames(24, intr, 0.0).collect();
    let mut perception = gt(&scene, 50);
    let perceive = |f: &o3dsim_msgs::frame::PosedFrame| perception.perceive(f);
    let (map, stats) = build_map(frames.clone(), perceive, &FusionParams::default(), |_| {}).unwrap();
    assert_eq!(map.trajectory.len(), 24);
    for (k, (pose, frame)) in map.trajectory.iter().zip(&frames).enumerate() {
        assert_eq!((pose.frame_index, pose.stamp_ns), (k as u32, frame.stamp_ns));
        let t = frame.world_from_camera.translation.vector;
        assert!((f64::from(pose.map_from_camera_translation_m[0]) - t.x).abs() < 1e-5);
        // The heading is the optical axis on the floor: orbit poses look towards the centre.
        let yaw = pose.heading_yaw_rad();
        let to_centre = (-t.y).atan2(-t.x);
        let diff = (yaw - to_centre).rem_euclid(std::f64::consts::TAU);
        assert!(diff.min(std::f64::consts::TAU - diff) < 0.8, "frame {k}: heading {yaw:.2} vs {to_centre:.2}");
    }
    assert_eq!(stats.free_space_frames, 24, "the floor is in view from the first frame");
    let free = map.free_space.as_ref().expect("free space carved");
    assert!(free.floor_z_m.abs() < 0.02, "floor at z = 0: {}", free.floor_z_m);
    let at = |x: f64, y: f64| free.cell_of(x, y).map(|c| c[1] as usize * free.width_cells as usize + c[0] as usize);
    let free_n = |x: f64, y: f64| at(x, y).map_or(0, |i| free.free_frames[i]);
    let hit_n = |x: f64, y: f64| at(x, y).map_or(0, |i| free.hit_frames[i]);
    // Open floor between the furniture (inside the orbit and outside it) is free, seen often.
    for (x, y) in [(0.8, 0.0), (-0.9, 0.9), (0.0, -1.0), (2.2, 0.9)] {
        assert!(free_n(x, y) >= 3, "({x}, {y}) free in {} frames", free_n(x, y));
    }
    // Beyond the walls nothing is free; the walls and furniture are hit.
    for (x, y) in [(3.3, 0.0), (-3.3, 1.0), (0.0, 2.8), (1.0, -2.8)] {
        assert_eq!(free_n(x, y), 0, "({x}, {y}) behind a wall");
    }
    assert!(hit_n(2.97, 0.9) + hit_n(3.02, 0.9) > 0, "the wall at x = 3 m is not hit");
    // The table's sides (below the band's top) are hit; its top (0.75 m, above) is not carved
    // free even though rays pass over it.
    let table = scene.objects().find(|b| b.label == "table").expect("a table");
    let cells = (0..free.height_cells).flat_map(|r| (0..free.width_cells).map(move |c| [c, r]));
    let (mut table_hits, mut table_free) = (0, 0);
    for c in cells {
        let xy = free.cell_center_m(c);
        let i = c[1] as usize * free.width_cells as usize + c[0] as usize;
        if table.contains(&[xy[0] as f32, xy[1] as f32, 0.3], 0.05) {
            table_hits += usize::from(free.hit_frames[i] > 0);
        }
        if table.contains(&[xy[0] as f32, xy[1] as f32, 0.3], -0.1) {
            table_free += usize::from(free.free_frames[i] > 0);
        }
    }
    assert!(table_hits > 5, "table sides hit in {table_hits} cells");
    assert_eq!(table_free, 0, "cells under the table top carved free");
    // The file keeps both.
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("m.o3dsim");
    map.save_atomic(&path).unwrap();
    let back = Map::load(&path).unwrap();
    assert_eq!((back.trajectory, back.free_space), (map.trajectory, map.free_space));

    // Switched off: no free space, the trajectory still kept.
    let off = FusionParams { free_space_resolution_m: 0.0, ..FusionParams::default() };
    let (map, _) = build_map(frames, |f| gt(&scene, 50).perceive(f), &off, |_| {}).unwrap();
    assert!(map.free_space.is_none());
    assert_eq!(map.trajectory.len(), 24);
}

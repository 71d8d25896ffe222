# The paper's seven findings (docs/harness.md, "Scales and findings") as effects measured at CPU scale: which
# sweeps to run (with the cuts the compute budget forces), and per claim the effects, each a signed sum of table
# cells (mean over seeds) that the claim says is > 0, next to the same effect computed from the paper's table
# numbers (x100, as the tables print).
# Run (and, rerun after a kill, resume) every sweep below through the harness, then write reports/cpu/ (tables,
# FINDINGS.md, manifest.json):
#   python -m topomask.findings conf/findings/cpu.yaml
#   python -m topomask.report --findings conf/findings/cpu.yaml
# Each sweep below runs as  python -m topomask.run sweeps=<name> +scale=cpu seed=0,1,2 <its overrides>.
# Table names: T1-T7 are the main paper's tables and S1-S7 the supplementary's, numbered in the order the paper
# prints them; every paper_source names the table's \label (= the sweep's report.paper_label).
scale: cpu
seeds: [0, 1, 2]
# The CPU kind (topomask.harness.machine.cpu_kind) of the records made before records named theirs: every cell
# committed in reports/cpu/ was trained and scored on the project's 2-core AVX2 AMD EPYC, in fp32 (the CPU recipe
# resolved 32-true there), as the sessions that ran them noted. Their manifest rows state it; records made since
# carry their own.
unrecorded_cpu_kind: avx2
# the findings sweep set: sweep name -> extra overrides (a list of strings) beyond "+scale=cpu seed=0,1,2";
# overrides that cut cells for the compute budget go here and each cut is listed under `cuts`
# sensor=camera_lidar replaces the paper tables' camera-only setting (see `deviations`) in every sweep but T4's
sweeps:
  dataset_splits: []                                       # T1 (task=prepare: split statistics, no training;
                                                           # no effect reads it, listed so claim 3's T1 is reported)
  proposal_configurations: [sensor=camera_lidar]           # T2, eval-only
  multiple_proposal_ablation: [sensor=camera_lidar]        # T3, eval-only
  postprocess: [sensor=camera_lidar]                       # S4, eval-only
  threshold: [sensor=camera_lidar]                         # S5, eval-only
  metric_modes: [sensor=camera_lidar]                      # S3 (its Near trainings are split_wise's near cells)
  split_wise: [sensor=camera_lidar, "split=original,near,farA"]   # T6 (cut: farB, farC)
  mask_head_enhancements: [sensor=camera_lidar, "experiment=enh_base,enh_ml1m,enh_bda"]   # T5 (cut: enh_aux_bezier)
  sensor_modalities_long_range: ["split=original"]         # T4 (cut: near)
deviations:
  - "Camera + LiDAR instead of the paper's camera-only setting in every table but T4 (T2, T3, T5, T6, S3, S4, S5):
    at CPU scale the synthetic world's cameras render at 1/16 of AV2's resolution and show the lane paint only
    within about 12 m, so the camera-only CPU recipe reaches held-out mask DET_l 0.3 (docs/model.md, CPU recipe),
    which no effect of a few points could be told apart at; the CPU recipe's own sensor, camera + LiDAR, reaches
    4.8. T4 compares the two sensors, as the paper does."
cuts:
  - "split_wise: split=original,near,farA only (the paper's table also has farB and farC): 2 trainings per seed
    saved; claim 3 loses near - farB (paper +6.4) and near - farC (paper -0.7: the paper's own mask row has FarC
    above Near, 27.1 vs 26.4), claim 4 loses its farB and farC effects (paper +1.7 / +1.9 mask, +0.7 / +1.4 fusion)"
  - "sensor_modalities_long_range: split=original only (the paper's table also has near): 3 trainings per seed saved
    (its camera_lidar/near/r50 cell would be split_wise's near training); claim 5 is measured on the Original split, where
    the paper's effect is +8.2 to +9.4"
  - "mask_head_enhancements: experiment=enh_base,enh_ml1m,enh_bda only (the paper's table also has
    enh_aux_bezier): 1 training per seed saved; the table is cumulative (enh_ml1m = auxiliary Bezier head + ML1M),
    so the auxiliary-Bezier and ML1M steps are measured together as enh_ml1m - enh_base (paper +0.7); lost:
    enh_aux_bezier - enh_base (paper -0.2: the paper's auxiliary head alone does not help) and
    enh_ml1m - enh_aux_bezier (paper +0.9)"
  - "lidar_gains (S2) not run: it pins arch=topobda, so its trainings are all its own (4 per seed even at
    split=original); claim 5 uses T4 instead (the same effect on S2's Original rows: (50.2 - 32.6) - (52.6 - 42.9)
    = +7.9 OLS_l)"
# Training count (a training = a sweep's training-relevant overrides x seed; checked with
# topomask.harness.hashing.train_hash on the composed cells: the sweeps above give 8 distinct hashes per seed):
#   1. camera_lidar / original / r50, TopoMaskV3 (= enh_bda): proposal_configurations, multiple_proposal_ablation,
#      postprocess, threshold (eval-only re-decodes), split_wise original, mask_head_enhancements enh_bda,
#      sensor_modalities_long_range camera_lidar / r50
#   2. camera_lidar / near: split_wise near = metric_modes
#   3. camera_lidar / farA: split_wise farA
#   4-5. mask_head_enhancements enh_base, enh_ml1m
#   6-8. sensor_modalities_long_range camera / r50, camera / r100, camera_lidar / r100
#   8 per seed x 3 seeds = 24 trainings x 14 min = 336 min = 5.6 h <= 6 h on the 2-core AVX-512/AMX machine (bf16
#   convolutions; a ninth configuration would make 27 x 14 = 378 min = 6.3 h). On the 2-core AVX2 machine (fp32)
#   a camera + LiDAR training takes 17-18 min (0.7 s a step) when nothing else runs and up to 36 min beside other
#   work (manifest.json's train_wall_min), so the same 24 take 7 h or more there. Uncut, the same claims need
#   1 + 4 (split_wise) + 3 (enhancements) + 6 (sensor_modalities_long_range) + 8 (lidar_gains) = 22 per seed
#   = 66 trainings = 15.4 h.
claims:
  - id: offsets_heights
    title: "Offsets and heights beat baseline extraction; multi-point proposals beat single-point"
    paper_tables: [T2, T3]
    effects:
      - name: "single proposal (offset + height at the coarse points) over baseline extraction"
        sweep: proposal_configurations
        output_type: mask
        topology: remapped
        metric: OLS_l
        plus: [{proposals: single}]
        minus: [{proposals: none}]
        paper: 2.1
        paper_source: "Table T2 (table: proposal_configurations): Single Proposal 38.9 vs Baseline (No Prediction)
          36.8 OLS_l"
      - name: "multiple proposals over single proposal"
        sweep: proposal_configurations
        output_type: mask
        topology: remapped
        metric: OLS_l
        plus: [{proposals: multiple}]
        minus: [{proposals: single}]
        paper: 1.4
        paper_source: "Table T2 (table: proposal_configurations): Multiple Proposals 40.3 vs Single Proposal 38.9
          OLS_l"
      - name: "offset + height over neither (multiple proposals)"
        sweep: multiple_proposal_ablation
        output_type: mask
        topology: remapped
        metric: OLS_l
        plus: [{offset: true, height: true}]
        minus: [{offset: false, height: false}]
        paper: 3.5
        paper_source: "Table T3 (table: multiple_proposal_ablation_study): Offset + Height 40.3 vs No Prediction
          36.8 OLS_l"
      - name: "offset alone over neither (multiple proposals)"
        sweep: multiple_proposal_ablation
        output_type: mask
        topology: remapped
        metric: OLS_l
        plus: [{offset: true, height: false}]
        minus: [{offset: false, height: false}]
        paper: 1.4
        paper_source: "Table T3 (table: multiple_proposal_ablation_study): Only Offset 38.2 vs No Prediction 36.8
          OLS_l"
      - name: "height alone over neither (multiple proposals)"
        sweep: multiple_proposal_ablation
        output_type: mask
        topology: remapped
        metric: OLS_l
        plus: [{offset: false, height: true}]
        minus: [{offset: false, height: false}]
        paper: 2.6
        paper_source: "Table T3 (table: multiple_proposal_ablation_study): Only Height 39.4 vs No Prediction 36.8
          OLS_l"

  - id: postprocess_threshold
    title: "P4+Arc beats every other post-processing; OLS_l is flat in tau near 0.95 (within 1 point of tau = 0.8
      and 0.5; the paper's OLS_l is 40.3 from 0.7 to 0.95, 40.2 at 0.5)"
    paper_tables: [S4, S5]
    effects:
      - name: "P4+Arc over no post-processing"
        sweep: postprocess
        output_type: mask
        topology: remapped
        metric: OLS_l
        plus: [{postprocess: p4_arc}]
        minus: [{postprocess: none}]
        paper: 6.0
        paper_source: "Table S4 (table:postprocess_analysis): P4+Arc 40.7 vs None 34.7 OLS_l"
      - name: "P4+Arc over P2"
        sweep: postprocess
        output_type: mask
        topology: remapped
        metric: OLS_l
        plus: [{postprocess: p4_arc}]
        minus: [{postprocess: p2}]
        paper: 2.5
        paper_source: "Table S4 (table:postprocess_analysis): P4+Arc 40.7 vs P2 38.2 OLS_l"
      - name: "P4+Arc over P3"
        sweep: postprocess
        output_type: mask
        topology: remapped
        metric: OLS_l
        plus: [{postprocess: p4_arc}]
        minus: [{postprocess: p3}]
        paper: 1.2
        paper_source: "Table S4 (table:postprocess_analysis): P4+Arc 40.7 vs P3 39.5 OLS_l"
      - name: "P4+Arc over Arc"
        sweep: postprocess
        output_type: mask
        topology: remapped
        metric: OLS_l
        plus: [{postprocess: p4_arc}]
        minus: [{postprocess: arc}]
        paper: 8.5
        paper_source: "Table S4 (table:postprocess_analysis): P4+Arc 40.7 vs Arc 32.2 OLS_l"
      - name: "P4+Arc over P3+Arc"
        sweep: postprocess
        output_type: mask
        topology: remapped
        metric: OLS_l
        plus: [{postprocess: p4_arc}]
        minus: [{postprocess: p3_arc}]
        paper: 0.4
        paper_source: "Table S4 (table:postprocess_analysis): P4+Arc 40.7 vs P3+Arc 40.3 OLS_l"
      - name: "tau 0.95 against tau 0.8"
        sweep: threshold
        output_type: mask
        topology: remapped
        metric: OLS_l
        plus: [{tau: 0.95}]
        minus: [{tau: 0.8}]
        expect: flat
        tolerance: 1.0
        paper: 0.0
        paper_source: "Table S5 (table:threshold_analysis): tau 0.95 40.3 vs tau 0.80 40.3 OLS_l"
      - name: "tau 0.95 against tau 0.5"
        sweep: threshold
        output_type: mask
        topology: remapped
        metric: OLS_l
        plus: [{tau: 0.95}]
        minus: [{tau: 0.5}]
        expect: flat
        tolerance: 1.0
        paper: 0.1
        paper_source: "Table S5 (table:threshold_analysis): tau 0.95 40.3 vs tau 0.50 40.2 OLS_l"

  - id: overlap_inflates
    title: "Original scores above Near, and Near above FarA: overlap inflates scores (retrieval, pure memorisation,
      shows the Original-vs-Far drop without learning)"
    paper_tables: [T6, T1]
    effects:
      - name: "Original over Near (mask)"
        sweep: split_wise
        output_type: mask
        topology: remapped
        metric: OLS_l
        plus: [{split: original}]
        minus: [{split: near}]
        paper: 14.4
        paper_source: "Table T6 (table: split_wise_analysis): Mask Original 40.8 vs Near 26.4 OLS_l"
      - name: "Near over FarA (mask)"
        sweep: split_wise
        output_type: mask
        topology: remapped
        metric: OLS_l
        plus: [{split: near}]
        minus: [{split: farA}]
        paper: 5.2
        paper_source: "Table T6 (table: split_wise_analysis): Mask Near 26.4 vs FarA 21.2 OLS_l"
      - name: "Original over FarA (retrieval baseline)"
        sweep: split_wise
        output_type: retrieval
        topology: remapped
        metric: OLS_l
        plus: [{split: original}]
        minus: [{split: farA}]
        paper: null
        paper_source: "none: the paper has no retrieval baseline (topomask's; docs/harness.md, section Baselines)"

  - id: shift_robustness
    title: "Mask and Fusion degrade less than Bezier under a geographic shift (Original to FarA, and to Near)"
    paper_tables: [T6]
    # each effect: (Bezier Original - Bezier shifted) - (X Original - X shifted), absolute OLS_l points; the paper's
    # text quotes the same comparison as differences of relative drops (0.7-2.4 percentage points)
    effects:
      - name: "Bezier's Original-to-FarA drop minus Mask's"
        sweep: split_wise
        output_type: mask
        topology: remapped
        metric: OLS_l
        plus: [{output_type: bezier, split: original}, {output_type: mask, split: farA}]
        minus: [{output_type: bezier, split: farA}, {output_type: mask, split: original}]
        paper: 1.6
        paper_source: "Table T6 (table: split_wise_analysis): (Bezier 43.4 - 22.2) - (Mask 40.8 - 21.2) OLS_l"
      - name: "Bezier's Original-to-FarA drop minus Fusion's"
        sweep: split_wise
        output_type: fusion
        topology: remapped
        metric: OLS_l
        plus: [{output_type: bezier, split: original}, {output_type: fusion, split: farA}]
        minus: [{output_type: bezier, split: farA}, {output_type: fusion, split: original}]
        paper: 1.0
        paper_source: "Table T6 (table: split_wise_analysis): (Bezier 43.4 - 22.2) - (Fusion 42.5 - 22.3) OLS_l"
      - name: "Bezier's Original-to-Near drop minus Mask's"
        sweep: split_wise
        output_type: mask
        topology: remapped
        metric: OLS_l
        plus: [{output_type: bezier, split: original}, {output_type: mask, split: near}]
        minus: [{output_type: bezier, split: near}, {output_type: mask, split: original}]
        paper: 1.2
        paper_source: "Table T6 (table: split_wise_analysis): (Bezier 43.4 - 27.8) - (Mask 40.8 - 26.4) OLS_l"
      - name: "Bezier's Original-to-Near drop minus Fusion's"
        sweep: split_wise
        output_type: fusion
        topology: remapped
        metric: OLS_l
        plus: [{output_type: bezier, split: original}, {output_type: fusion, split: near}]
        minus: [{output_type: bezier, split: near}, {output_type: fusion, split: original}]
        paper: 1.0
        paper_source: "Table T6 (table: split_wise_analysis): (Bezier 43.4 - 27.8) - (Fusion 42.5 - 27.9) OLS_l"

  - id: lidar_long_range
    title: "LiDAR's gain grows at +-100 m compared with +-50 m (Original split)"
    paper_tables: [T4, S2]
    # each effect: (camera_lidar - camera at r100) - (camera_lidar - camera at r50), absolute OLS_l points
    effects:
      - name: "LiDAR gain at r100 minus at r50 (Bezier)"
        sweep: sensor_modalities_long_range
        output_type: bezier
        topology: remapped
        metric: OLS_l
        plus: [{split: original, sensor: camera_lidar, range: r100}, {split: original, sensor: camera, range: r50}]
        minus: [{split: original, sensor: camera, range: r100}, {split: original, sensor: camera_lidar, range: r50}]
        paper: 9.4
        paper_source: "Table T4 (table: sensor_modalities_long_range), Original, Bezier: (Cam+LiDAR 50.0 - Camera
          32.5 at +-100 m) - (51.6 - 43.5 at +-50 m) OLS_l"
      - name: "LiDAR gain at r100 minus at r50 (Mask)"
        sweep: sensor_modalities_long_range
        output_type: mask
        topology: remapped
        metric: OLS_l
        plus: [{split: original, sensor: camera_lidar, range: r100}, {split: original, sensor: camera, range: r50}]
        minus: [{split: original, sensor: camera, range: r100}, {split: original, sensor: camera_lidar, range: r50}]
        paper: 9.0
        paper_source: "Table T4 (table: sensor_modalities_long_range), Original, Mask: (Cam+LiDAR 46.9 - Camera 31.0
          at +-100 m) - (47.7 - 40.8 at +-50 m) OLS_l"
      - name: "LiDAR gain at r100 minus at r50 (Fusion)"
        sweep: sensor_modalities_long_range
        output_type: fusion
        topology: remapped
        metric: OLS_l
        plus: [{split: original, sensor: camera_lidar, range: r100}, {split: original, sensor: camera, range: r50}]
        minus: [{split: original, sensor: camera, range: r100}, {split: original, sensor: camera_lidar, range: r50}]
        paper: 8.2
        paper_source: "Table T4 (table: sensor_modalities_long_range), Original, Fusion: (Cam+LiDAR 48.6 - Camera
          32.9 at +-100 m) - (50.0 - 42.5 at +-50 m) OLS_l"

  - id: enhancements
    title: "Each enhancement helps: auxiliary Bezier with ML1M (the paper's prerequisite pair), then BDA"
    paper_tables: [T5]
    # cumulative rows (conf/experiment/enh_*.yaml): enh_base (MA, MM, no Bezier head) -> enh_aux_bezier (+ Bezier
    # head) -> enh_ml1m (+ ML1M matcher) -> enh_bda (+ BDA attention); enh_aux_bezier is cut (see cuts)
    effects:
      - name: "auxiliary Bezier + ML1M over the base mask head"
        sweep: mask_head_enhancements
        output_type: mask
        topology: remapped
        metric: OLS_l
        plus: [{method: enh_ml1m}]
        minus: [{method: enh_base}]
        paper: 0.7
        paper_source: "Table T5 (table: mask_head_enhancements): + ML1M (from MM) 41.1 vs Base Mask Head 40.4 OLS_l"
      - name: "BDA over ML1M"
        sweep: mask_head_enhancements
        output_type: mask
        topology: remapped
        metric: OLS_l
        plus: [{method: enh_bda}]
        minus: [{method: enh_ml1m}]
        paper: 0.4
        paper_source: "Table T5 (table: mask_head_enhancements): + BDA (from MA) 41.5 vs + ML1M (from MM) 41.1 OLS_l"

  - id: remapping_inflates
    title: "Remapping inflates TOP_ll, and unevenly across methods (more for Fusion than for Mask)"
    paper_tables: [S3]
    # Per vertex, each mode ranks the same predicted edges in the same order: remapped adds, after v1.1's, those
    # with confidence in (0.05, 0.5] and before the unmatched-negative penalties, and fixed adds, after remapped's,
    # those in (0.01 + eps, 0.05]; added entries contribute only non-negative AP terms, so
    # fixed >= remapped >= v1.1 by construction (up to scores within eps32 of a threshold). The first two
    # effects can therefore only be ~0 or positive: their verdict says whether the boost is there beyond seed
    # noise (it needs true edges scored in (0.05, 0.5]) and how large; the third, Fusion's boost minus Mask's,
    # can have either sign (the paper's is +0.7).
    # "The fixed metric removes that" is no effect here: the paper has no fixed column (the fixed metric is
    # topomask's extension, metric_modes' third column), and fixed - v1.1 >= 0 (like fixed - remapped >= 0) holds
    # by construction, so no sign test of it can fail. What the paper shows is that remapping's boost depends on
    # how a method's confidences fall around 0.5 (its S3 text: TopoMLP's high-confidence outputs gain 1.5, TopoNet
    # 6.5); metric_modes reports the fixed column beside the other two (mean +- std over seeds), without a verdict.
    effects:
      - name: "remapped over v1.1 TOP_ll (Mask)"
        sweep: metric_modes
        output_type: mask
        topology: remapped
        metric: TOP_ll
        plus: [{topology: remapped}]
        minus: [{topology: v1.1}]
        paper: 7.8
        paper_source: "Table S3 (table: near_split_remapped_comparison): TopoMaskV3 (M) remapped 13.6 vs flawed 5.8
          TOP_ll"
      - name: "remapped over v1.1 TOP_ll (Fusion)"
        sweep: metric_modes
        output_type: fusion
        topology: remapped
        metric: TOP_ll
        plus: [{topology: remapped}]
        minus: [{topology: v1.1}]
        paper: 8.5
        paper_source: "Table S3 (table: near_split_remapped_comparison): TopoMaskV3 (F) remapped 15.1 vs flawed 6.6
          TOP_ll"
      - name: "Fusion's remapping boost minus Mask's (uneven)"
        sweep: metric_modes
        output_type: fusion
        topology: remapped
        metric: TOP_ll
        plus: [{output_type: fusion, topology: remapped}, {output_type: mask, topology: v1.1}]
        minus: [{output_type: fusion, topology: v1.1}, {output_type: mask, topology: remapped}]
        paper: 0.7
        paper_source: "Table S3 (table: near_split_remapped_comparison): TopoMaskV3 (F) +8.5 (15.1 - 6.6) vs
          TopoMaskV3 (M) +7.8 (13.6 - 5.8) TOP_ll"

# Class schemes and the mappings between them, as data (read by autoseg.classes).
#
# A *scheme* names the classes of one product or label set, id -> name, with display colours.
# A *mapping* sends every id of one scheme to an id of another (or to `ignore`, written 255).
# Render codes: land cover ids are rendered as they are; the renderer adds SKY (254) and
# UNKNOWN (255). Mapping a rendered label to a class set sends 254 to that set's `sky` class and
# 255 to 255 (unknown / ignore).
schemes:
  dynamic-world:
    description: Google Dynamic World V1 `label` band (10 m)
    classes:
      0: {name: water, color: "#419bdf"}
      1: {name: trees, color: "#397d49"}
      2: {name: grass, color: "#88b053"}
      3: {name: flooded_vegetation, color: "#7a87c6"}
      4: {name: crops, color: "#e49635"}
      5: {name: shrub_and_scrub, color: "#dfc35a"}
      6: {name: built, color: "#c4281b"}
      7: {name: bare, color: "#a59b8f"}
      8: {name: snow_and_ice, color: "#b39fe1"}
  io-lulc:
    description: Impact Observatory annual LULC v02 (Planetary Computer io-lulc-annual-v02, 10 m)
    classes:
      0: {name: no_data, color: "#000000"}
      1: {name: water, color: "#419bdf"}
      2: {name: trees, color: "#397d49"}
      4: {name: flooded_vegetation, color: "#7a87c6"}
      5: {name: crops, color: "#e49635"}
      7: {name: built_area, color: "#c4281b"}
      8: {name: bare_ground, color: "#a59b8f"}
      9: {name: snow_ice, color: "#a8ebff"}
      10: {name: clouds, color: "#616161"}
      11: {name: rangeland, color: "#e3e2c3"}
  esa-worldcover:
    description: ESA WorldCover 10 m (Planetary Computer esa-worldcover, asset `map`)
    classes:
      0: {name: no_data, color: "#000000"}
      10: {name: tree_cover, color: "#006400"}
      20: {name: shrubland, color: "#ffbb22"}
      30: {name: grassland, color: "#ffff4c"}
      40: {name: cropland, color: "#f096ff"}
      50: {name: built_up, color: "#fa0000"}
      60: {name: bare_sparse_vegetation, color: "#b4b4b4"}
      70: {name: snow_and_ice, color: "#f0f0f0"}
      80: {name: permanent_water, color: "#0064c8"}
      90: {name: herbaceous_wetland, color: "#0096a0"}
      95: {name: mangroves, color: "#00cf75"}
      100: {name: moss_and_lichen, color: "#fae6a0"}
  chesapeake-7:
    description: >-
      Chesapeake Conservancy land cover, 7 classes (Planetary Computer chesapeake-lc-7, 1 m;
      classes and colours as the collection's template). Pixel value 15 is the product's nodata
      (autoseg reads it as 255); 7 is the Aberdeen Proving Ground, a military area the product
      leaves unclassified (mapped to ignore).
    classes:
      1: {name: water, color: "#00c5ff"}
      2: {name: tree_canopy_and_shrubs, color: "#267300"}
      3: {name: low_vegetation, color: "#a3ff73"}
      4: {name: barren, color: "#ffaa00"}
      5: {name: impervious_surfaces, color: "#9c9c9c"}
      6: {name: impervious_roads, color: "#000000"}
      7: {name: aberdeen_proving_ground, color: "#c500ff"}
  chesapeake-13:
    description: >-
      Chesapeake Conservancy land cover, 13 classes (Planetary Computer chesapeake-lc-13, 1 m;
      classes and colours as the collection's template). Pixel value 0 is the product's nodata
      (autoseg reads it as 255); 13 is the Aberdeen Proving Ground, left unclassified (ignore).
    classes:
      1: {name: water, color: "#00c5ff"}
      2: {name: emergent_wetlands, color: "#00a884"}
      3: {name: tree_canopy, color: "#267300"}
      4: {name: shrubland, color: "#4ce600"}
      5: {name: low_vegetation, color: "#a3ff73"}
      6: {name: barren, color: "#ffaa00"}
      7: {name: structures, color: "#ff0000"}
      8: {name: impervious_surfaces, color: "#9c9c9c"}
      9: {name: impervious_roads, color: "#000000"}
      10: {name: tree_canopy_over_structures, color: "#737300"}
      11: {name: tree_canopy_over_impervious_surfaces, color: "#e6e600"}
      12: {name: tree_canopy_over_impervious_roads, color: "#ffff73"}
      13: {name: aberdeen_proving_ground, color: "#c500ff"}
  openearthmap:
    description: >-
      OpenEarthMap land cover, 8 classes (Xia et al. 2023; 0.25-0.5 m; the paper uses the
      predictions of OEM's pretrained U-Net). Ids as in the dataset's label images, colours OEM's
      palette; 0 is OEM's unknown / unlabelled (mapped to ignore).
    classes:
      0: {name: unknown, color: "#000000"}
      1: {name: bareland, color: "#800000"}
      2: {name: rangeland, color: "#00ff24"}
      3: {name: developed_space, color: "#949494"}
      4: {name: road, color: "#ffffff"}
      5: {name: tree, color: "#226126"}
      6: {name: water, color: "#0045ff"}
      7: {name: agriculture_land, color: "#4bb549"}
      8: {name: building, color: "#de1f07"}
  cm6:
    description: CM-6 evaluation class set (paper, Sec. V)
    classes:
      0: {name: water, color: "#2f6fd6"}
      1: {name: trees, color: "#1e7b31"}
      2: {name: low_vegetation, color: "#9fd35a"}
      3: {name: built, color: "#d23c2c"}
      4: {name: ground, color: "#a8865a"}
      5: {name: sky, color: "#9fd9f5"}
  cm5:
    description: CM-5 evaluation class set
    classes:
      0: {name: water, color: "#2f6fd6"}
      1: {name: vegetation, color: "#3f9d3a"}
      2: {name: built, color: "#d23c2c"}
      3: {name: ground, color: "#a8865a"}
      4: {name: sky, color: "#9fd9f5"}
  cm3:
    description: CM-3 evaluation class set
    classes:
      0: {name: water, color: "#2f6fd6"}
      1: {name: land, color: "#8a7a3a"}
      2: {name: sky, color: "#9fd9f5"}
  cart:
    description: >-
      Caltech Aerial RGB-Thermal (CART) ground truth masks (Lee et al., ECCV 2024;
      aerorobotics/caltech-aerial-rgbt-dataset README and color/class_color_mapping.csv): 12 ids,
      0 unknown and 1 background ignored. A ground-truth scheme, not a land cover product: its
      CM-6 mapping is under `ground_truth_mappings` below (written into campaign.yaml
      `labels.mapping` by autoseg.importers.cart).
    classes:
      0: {name: unknown, color: "#ff2400"}
      1: {name: background, color: "#000000"}
      2: {name: bare_ground, color: "#f2d8c4"}
      3: {name: rocky_terrain, color: "#594636"}
      4: {name: developed_structures, color: "#a6a6a6"}
      5: {name: road, color: "#52595a"}
      6: {name: shrubs, color: "#9be600"}
      7: {name: trees, color: "#008a35"}
      8: {name: sky, color: "#00d8f5"}
      9: {name: water, color: "#0d7ffc"}
      10: {name: vehicles, color: "#fff900"}
      11: {name: person, color: "#fe00aa"}
  crf7:
    description: the dense CRF's 7 common land cover classes
    classes:
      0: {name: water, color: "#2f6fd6"}
      1: {name: trees, color: "#1e7b31"}
      2: {name: low_vegetation, color: "#9fd35a"}
      3: {name: shrub, color: "#dfc35a"}
      4: {name: wetland, color: "#7a87c6"}
      5: {name: built, color: "#d23c2c"}
      6: {name: bare, color: "#a8865a"}

# Class sets evaluated (CM-6/5/3) carry a `sky` class; the renderer's SKY code maps there.
class_sets: [cm6, cm5, cm3]

mappings:
  # Rules every product mapping keeps (tests/test_classes.py enforces the first):
  # * <product>->cm6 equals <product>->crf7->cm6 for every id: a run refined by the land cover CRF
  #   (crf7 ids, evaluated through crf7->cm6) and an unrefined run (the product mapped to cm6
  #   directly) give each product class the same CM class; cm5 / cm3 compose through cm6.
  # * Snow and ice is `ignore` (255) in every product and every path (cm6 and crf7), as in the
  #   paper's code (don't-care): the evaluation sets have no snow class, so any CM class would be
  #   a guess scored as a fact. (Before, it was `ground` in cm6 and `bare` in crf7.)
  # * A product's no-data / cloud / unclassified codes are `ignore`.

  # ---- land cover products -> CM-6
  dynamic-world->cm6:
    water: water
    trees: trees
    grass: low_vegetation
    flooded_vegetation: low_vegetation
    crops: low_vegetation
    shrub_and_scrub: low_vegetation
    built: built
    bare: ground
    snow_and_ice: ignore  # paper's code: don't-care (255), see the rules above
  io-lulc->cm6:
    no_data: ignore
    water: water
    trees: trees
    flooded_vegetation: low_vegetation
    crops: low_vegetation
    built_area: built
    bare_ground: ground
    snow_ice: ignore  # as Dynamic World's snow_and_ice (paper's code: don't-care)
    clouds: ignore
    rangeland: low_vegetation
  esa-worldcover->cm6:
    no_data: ignore
    tree_cover: trees
    shrubland: low_vegetation
    grassland: low_vegetation
    cropland: low_vegetation
    built_up: built
    bare_sparse_vegetation: ground
    snow_and_ice: ignore  # as Dynamic World's snow_and_ice (paper's code: don't-care)
    permanent_water: water
    herbaceous_wetland: low_vegetation
    mangroves: trees  # mangroves are trees (woody canopy seen from above); crf7 agrees
    moss_and_lichen: low_vegetation
  chesapeake-7->cm6:
    water: water
    tree_canopy_and_shrubs: trees
    low_vegetation: low_vegetation
    barren: ground
    impervious_surfaces: built
    impervious_roads: built
    aberdeen_proving_ground: ignore
  chesapeake-13->cm6:
    water: water
    emergent_wetlands: low_vegetation  # herbaceous wetland, as Dynamic World's flooded_vegetation
    tree_canopy: trees
    shrubland: low_vegetation  # as Dynamic World's shrub_and_scrub
    low_vegetation: low_vegetation
    barren: ground
    structures: built
    impervious_surfaces: built
    impervious_roads: built
    # Tree canopy over X -> trees: from the UAV's oblique view the canopy is what the camera sees
    # (the roof, pavement or road under it is hidden), as tree_canopy_and_shrubs in chesapeake-7.
    tree_canopy_over_structures: trees
    tree_canopy_over_impervious_surfaces: trees
    tree_canopy_over_impervious_roads: trees
    aberdeen_proving_ground: ignore  # unclassified by the product
  openearthmap->cm6:
    unknown: ignore
    bareland: ground
    # rangeland: OEM's non-cropped grass and shrub (OEM has no separate grass or shrub class)
    rangeland: low_vegetation
    # developed space: OEM's man-made surfaces other than buildings and roads (pavement, parking
    # lots, sidewalks, plazas): built, as Chesapeake's impervious surfaces
    developed_space: built
    road: built
    tree: trees
    water: water
    agriculture_land: low_vegetation
    building: built

  # ---- coarsening of the evaluation sets
  cm6->cm5: {water: water, trees: vegetation, low_vegetation: vegetation, built: built, ground: ground, sky: sky}
  cm6->cm3: {water: water, trees: land, low_vegetation: land, built: land, ground: land, sky: sky}
  cm5->cm3: {water: water, vegetation: land, built: land, ground: land, sky: sky}

  # ---- land cover products -> the CRF's 7 common classes
  dynamic-world->crf7:
    water: water
    trees: trees
    grass: low_vegetation
    flooded_vegetation: wetland
    crops: low_vegetation
    shrub_and_scrub: shrub
    built: built
    bare: bare
    snow_and_ice: ignore  # paper's code: don't-care (255), see the rules above
  io-lulc->crf7:
    no_data: ignore
    water: water
    trees: trees
    flooded_vegetation: wetland
    crops: low_vegetation
    built_area: built
    bare_ground: bare
    snow_ice: ignore  # as in io-lulc->cm6
    clouds: ignore
    rangeland: shrub  # IO's rangeland merges grass and scrub; cm6 low_vegetation either way
  esa-worldcover->crf7:
    no_data: ignore
    tree_cover: trees
    shrubland: shrub
    grassland: low_vegetation
    cropland: low_vegetation
    built_up: built
    bare_sparse_vegetation: bare
    snow_and_ice: ignore  # as in esa-worldcover->cm6
    permanent_water: water
    herbaceous_wetland: wetland
    # mangroves are trees, not wetland: crf7 wetland is herbaceous (-> cm6 low_vegetation), and
    # mapping mangroves there made refined runs call them low_vegetation where unrefined runs
    # called them trees
    mangroves: trees
    moss_and_lichen: low_vegetation
  chesapeake-7->crf7:
    water: water
    tree_canopy_and_shrubs: trees
    low_vegetation: low_vegetation
    barren: bare
    impervious_surfaces: built
    impervious_roads: built
    aberdeen_proving_ground: ignore
  chesapeake-13->crf7:
    water: water
    emergent_wetlands: wetland
    tree_canopy: trees
    shrubland: shrub
    low_vegetation: low_vegetation
    barren: bare
    structures: built
    impervious_surfaces: built
    impervious_roads: built
    tree_canopy_over_structures: trees  # the canopy is what is seen (see chesapeake-13->cm6)
    tree_canopy_over_impervious_surfaces: trees
    tree_canopy_over_impervious_roads: trees
    aberdeen_proving_ground: ignore
  openearthmap->crf7:
    unknown: ignore
    bareland: bare
    # rangeland -> low_vegetation, not shrub: OEM has no grass class, so its rangeland holds the
    # lawns, meadows and pasture that make most of it (IO-LULC's rangeland, defined with scrub,
    # is shrub); cm6 low_vegetation either way
    rangeland: low_vegetation
    developed_space: built
    road: built
    tree: trees
    water: water
    agriculture_land: low_vegetation
    building: built
  crf7->cm6: {water: water, trees: trees, low_vegetation: low_vegetation, shrub: low_vegetation,
              wetland: low_vegetation, built: built, bare: ground}

# Ground-truth datasets -> CM-6. Kept apart from `mappings` (land cover products, which must
# also map to crf7 and agree through it; a ground-truth scheme has a sky class crf7 lacks and is
# never refined). Read by autoseg.importers, written into campaign.yaml `labels.mapping`.
ground_truth_mappings:
  # the paper's code (connorlee77/aerial-auto-segment, autoseg_eval/utils.py common_cartd_name2idx,
  # CART ids minus 2): vehicles and person are don't-care; CM-5 / CM-3 follow through cm6
  cart->cm6:
    unknown: ignore
    background: ignore
    bare_ground: ground
    rocky_terrain: ground
    developed_structures: built
    road: built
    shrubs: low_vegetation
    trees: trees
    sky: sky
    water: water
    vehicles: ignore
    person: ignore

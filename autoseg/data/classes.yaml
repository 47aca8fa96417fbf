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
      Chesapeake Conservancy land cover, 7 classes (Planetary Computer chesapeake-lc-7, 1 m).
      Pixel value 0 is the product's nodata (autoseg reads it as 255); 7 is the Aberdeen Proving
      Ground, a military area the product leaves unclassified (mapped to ignore).
    classes:
      1: {name: water, color: "#00c5ff"}
      2: {name: tree_canopy_and_shrubs, color: "#267300"}
      3: {name: low_vegetation, color: "#a3ff73"}
      4: {name: barren, color: "#ffaa00"}
      5: {name: impervious_surfaces, color: "#9c9c9c"}
      6: {name: impervious_roads, color: "#000000"}
      7: {name: aberdeen_proving_ground, color: "#ff0000"}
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
  # land cover products -> CM-6
  dynamic-world->cm6: {water: water, trees: trees, grass: low_vegetation, flooded_vegetation: low_vegetation,
                       crops: low_vegetation, shrub_and_scrub: low_vegetation, built: built, bare: ground,
                       snow_and_ice: ground}
  io-lulc->cm6: {no_data: ignore, water: water, trees: trees, flooded_vegetation: low_vegetation, crops: low_vegetation,
                 built_area: built, bare_ground: ground, snow_ice: ground, clouds: ignore, rangeland: low_vegetation}
  esa-worldcover->cm6: {no_data: ignore, tree_cover: trees, shrubland: low_vegetation, grassland: low_vegetation,
                        cropland: low_vegetation, built_up: built, bare_sparse_vegetation: ground, snow_and_ice: ground,
                        permanent_water: water, herbaceous_wetland: low_vegetation, mangroves: trees,
                        moss_and_lichen: low_vegetation}
  chesapeake-7->cm6: {water: water, tree_canopy_and_shrubs: trees, low_vegetation: low_vegetation,
                      barren: ground, impervious_surfaces: built, impervious_roads: built,
                      aberdeen_proving_ground: ignore}
  # coarsening of the evaluation sets
  cm6->cm5: {water: water, trees: vegetation, low_vegetation: vegetation, built: built, ground: ground, sky: sky}
  cm6->cm3: {water: water, trees: land, low_vegetation: land, built: land, ground: land, sky: sky}
  cm5->cm3: {water: water, vegetation: land, built: land, ground: land, sky: sky}
  # land cover products -> the CRF's 7 common classes
  dynamic-world->crf7: {water: water, trees: trees, grass: low_vegetation, flooded_vegetation: wetland,
                        crops: low_vegetation, shrub_and_scrub: shrub, built: built, bare: bare, snow_and_ice: bare}
  io-lulc->crf7: {no_data: ignore, water: water, trees: trees, flooded_vegetation: wetland, crops: low_vegetation,
                  built_area: built, bare_ground: bare, snow_ice: bare, clouds: ignore, rangeland: shrub}
  esa-worldcover->crf7: {no_data: ignore, tree_cover: trees, shrubland: shrub, grassland: low_vegetation,
                         cropland: low_vegetation, built_up: built, bare_sparse_vegetation: bare, snow_and_ice: bare,
                         permanent_water: water, herbaceous_wetland: wetland, mangroves: wetland,
                         moss_and_lichen: low_vegetation}
  chesapeake-7->crf7: {water: water, tree_canopy_and_shrubs: trees, low_vegetation: low_vegetation,
                       barren: bare, impervious_surfaces: built, impervious_roads: built,
                       aberdeen_proving_ground: ignore}
  crf7->cm6: {water: water, trees: trees, low_vegetation: low_vegetation, shrub: low_vegetation,
              wetland: low_vegetation, built: built, bare: ground}

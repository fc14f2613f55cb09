# Tolerances for vertical track geometry (longitudinal level) of the Spanish
# standard N.R.V. 7-3-5.5, as tabulated in Table 1 of the paper. Loaded by the
# caller and passed to trackcal.model.defects.NrvLimits.from_dict(document["limits"]).
kind: standard
standard: N.R.V. 7-3-5.5
source: >-
  Mantenimiento de Infraestructuras Renfe. N.R.V. 7-3-5.5. Calificacion de
  via. Nivelacion longitudinal. Madrid: Centro de Publicaciones del Ministerio
  de Obras Publicas, 1983. Values as in Real et al., "Development of a system
  to obtain vertical track geometry measuring axle-box accelerations from
  in-service trains", Journal of Vibroengineering, Table 1.
definitions:
  difference: "|z(s)| > difference_mm: deviation of the rail from its design level"
  variation: "|z(s) - z(s - variation_base_m)| > limit: change of level over the base"
limits:
  # Differences: +-25 mm at every line speed.
  difference_mm: 25
  # Variations over 3 m: 8 mm below 120 km/h, 6 mm at and above.
  variation_below_120_mm: 8
  variation_at_or_above_120_mm: 6
  variation_base_m: 3
  speed_threshold_km_per_h: 120

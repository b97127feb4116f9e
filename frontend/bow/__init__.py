"""Bag-of-visual-words stack on the sphere: bearings, incremental codebook, feature density, scores.

Shared by the methods ``sphere-tsidf`` and ``bovw-tfidf`` (``frontend.methods.sphere_tsidf``):

- ``bearings``: image points to unit bearing vectors with the frame's camera model;
- ``codebook``: incremental codebook (words equal within a Euclidean radius) over a nearest-word
  index: ``word_tree`` (incremental hierarchical k-means tree, cost growing with log W, the
  default) or ``word_cells`` (inverted file, cost growing with W), both storing their words in
  ``buckets`` partitioned by ``kmeans`` (seeded spherical k-means);
- ``density``: feature-density ring histograms on the sphere and their Tanimoto similarity;
- ``inverted_index``: word -> places it was seen in, with each occurrence's histogram;
- ``scoring``: tf-idf (Angeli et al. 2008, eq. 3 of seed 002) and ts-idf (eqs. 4-6) per place;
- ``verification``: RANSAC of an epipolar constraint on matched bearings, relative heading;
- ``relative_pose``: a place triangulated against its odometry neighbours and the query's metric
  planar pose in it (the loop constraint's translation).
"""

__all__: list[str] = []

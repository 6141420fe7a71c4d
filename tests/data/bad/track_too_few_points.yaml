name: corpus
closed: true
spacing: 0.1
width_left: 1.0
width_right: 1.0
centerline:
- [5.0, 0.0]
- [4.9384, 0.7822]
- [4.7553, 1.5451]

{name: corpus, closed: true, spacing: 0.1, width_left: 1.0, width_right: 1.0, centerline: '0,0
    1,1'}

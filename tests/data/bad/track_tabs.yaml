name: x
	centerline: []

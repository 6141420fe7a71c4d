objective: {kind: ofr

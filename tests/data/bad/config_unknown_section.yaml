turbo: true

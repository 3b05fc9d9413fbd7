# expect: name
name: ../../etc/passwd

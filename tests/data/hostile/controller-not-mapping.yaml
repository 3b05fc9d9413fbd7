# expect: controller
controller: gpc
